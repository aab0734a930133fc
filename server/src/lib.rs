//! capgrasp-server: the axum web service and the `capgrasp` command-line tool.

pub mod cli;
