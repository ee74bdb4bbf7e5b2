//! The `isnc` command line ([`isnc_host::cli`]).

// OpenBLAS's own control (Debian's libopenblas-dev, linked by isnc-host/build.rs).
extern "C" {
    fn openblas_set_num_threads(num_threads: std::ffi::c_int);
}

/// Single-threaded BLAS and LAPACK. Clarabel's PSD cones (the reference SDP) call them on
/// 2-24 x 2-24 matrices, where OpenBLAS's worker threads only spin: `isnc check allocation
/// --slots 60 --seed 11` took 161 s user + 38 s system CPU with them and 128 s + 0.8 s without
/// (README, "Campaigns on a cluster"), while the commands already run their independent problems
/// in parallel (rayon). Set at start-up, not by `OPENBLAS_NUM_THREADS`, which OpenBLAS reads
/// when it is loaded, before `main`.
fn single_threaded_blas() {
    // SAFETY: an OpenBLAS entry point without preconditions (it only sets the thread count
    // used by later calls), called before any thread uses BLAS.
    #[allow(unsafe_code)]
    unsafe {
        openblas_set_num_threads(1);
    }
}

fn main() -> std::process::ExitCode {
    single_threaded_blas();
    isnc_host::cli::main()
}
