//! The `capgrasp` binary: one CLI over the same library functions the REST API uses.

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    capgrasp_server::cli::main()
}
