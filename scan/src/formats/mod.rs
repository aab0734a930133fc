//! One module per file format, each with its reader and writer.

pub(crate) mod lzf;
pub(crate) mod obj;
pub(crate) mod pcd;
pub(crate) mod ply;
pub(crate) mod stl;
pub(crate) mod xyz;
