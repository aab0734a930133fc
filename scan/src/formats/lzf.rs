//! LZF (de)compression for PCD binary_compressed.
