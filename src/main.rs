//! `gyroscan`: parse the command line, run, print any error on one line.
//! Exit codes: 0 success, 1 runtime failure, 2 bad input.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    quiet_vulkan_layers();
    let cli = gyroscan::cli::Cli::parse();
    match gyroscan::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Every error's message already carries its cause.
            eprintln!("gyroscan: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// Mesa's implicit Vulkan layer `VK_LAYER_MESA_device_select` only orders the adapters (gyroscan
/// ranks them itself: discrete, integrated, virtual, software), and it tries a Wayland
/// connection on every enumeration, which prints "XDG_RUNTIME_DIR is invalid" on a machine
/// without a desktop. It is left out unless the user chose a device with it
/// (`MESA_VK_DEVICE_SELECT`) or set `NODEVICE_SELECT` themselves. Done first, while the
/// process has one thread.
fn quiet_vulkan_layers() {
    let chosen = ["MESA_VK_DEVICE_SELECT", "NODEVICE_SELECT"];
    if chosen.iter().all(|k| std::env::var_os(k).is_none()) {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
}
