//! `cargo xtask <command>`: the transsc-rs driver (see the `xtask` library).

use clap::Parser;

fn main() -> std::process::ExitCode {
    keep_freed_memory();
    let cli = xtask::Cli::parse();
    match xtask::dispatch(cli.command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", xtask::output::error_text(&err));
            std::process::ExitCode::FAILURE
        }
    }
}

/// Keeps glibc from handing large freed buffers back to the kernel. A training step frees and
/// reallocates hundreds of MiB of activations and gradients; with glibc's defaults many of them
/// are `mmap`ed and `munmap`ed each step, so every page faults in afresh (about 40 k faults
/// and their TLB shoot-downs a step at the paper's sizes). Served from a heap that is never
/// trimmed, the next step reuses resident pages. Peak memory is unchanged: what is kept is
/// what the previous step already used.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // 32 MiB is the largest threshold glibc accepts on 64-bit; anything larger is still
        // mmapped (and is rare here). The return values only say whether a setting was taken.
        // SAFETY: mallopt only adjusts allocator parameters; called before any thread starts.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
            libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        }
    }
}
