//! The `esd-replay` binary: parses the command line and dispatches to the library.

mod cli;

/// mimalloc: glibc's allocator fragments under the workers' large per-frame buffers (decoded
/// frames, model tensors) and the heap grows with the recording's length; mimalloc keeps peak
/// memory flat (benches/README.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    cli::main()
}
