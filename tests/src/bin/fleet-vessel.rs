fn main() -> std::process::ExitCode {
    vessel::cli::main_with_args(std::env::args_os())
}
