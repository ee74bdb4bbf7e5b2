//! Prints the `[users]` table of a scenario file for a layout seed (docs/design.md §3: K users
//! uniform in [50, 450]^2): `cargo run -p isnc-host --example gu_layout -- SEED [K]`.

fn main() {
    let mut args = std::env::args().skip(1);
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(7);
    let k: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(10);
    println!("[users]\nlayout_seed = {seed}\npositions = [");
    for p in isnc_host::scenario::random_users(seed, k) {
        println!("  [{:.6}, {:.6}],", p[0], p[1]);
    }
    println!("]");
}
