fn main() -> std::process::ExitCode {
    rotortwin::cli::main()
}
