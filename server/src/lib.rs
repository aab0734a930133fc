//! capgrasp-server: the axum web service and the `capgrasp` command-line tool.
//!
//! - [`app`]: configuration, state, router and a gracefully stopping server.
//! - [`routes`]: the REST API under `/api/v1`, one module per resource.
//! - [`auth`], [`idempotency`], [`protect`], [`throttle`], [`error`], [`extract`]: what
//!   every request goes through.
//! - [`openapi`]: the generated OpenAPI document and the API page.
//! - [`seed`]: first-start admin and demo data.
//! - [`pages`]: the server-rendered dashboards under `/dash` (methods, runs, review).
//! - [`frontend`]: the built workbench at `/`, compressed, with its cache policy.

pub mod app;
pub mod auth;
pub mod cli;
pub mod error;
pub mod extract;
pub mod frontend;
pub mod idempotency;
pub mod openapi;
pub mod pages;
pub mod protect;
pub mod routes;
pub mod seed;
pub mod throttle;
