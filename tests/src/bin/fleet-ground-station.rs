fn main() -> std::process::ExitCode {
    ground_station::cli::main_with_args(std::env::args_os())
}
