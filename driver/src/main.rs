//! The `ivr` executable: all logic lives in the `driver` library.
fn main() {
    std::process::exit(driver::main_with_args(std::env::args_os()));
}
