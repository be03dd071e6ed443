//! Prints the allocation benchmark figures as JSON:
//! `cargo run -p vigna-alloc --release --example alloc_bench`.
fn main() {
    match vigna_alloc::bench::run() {
        Ok(b) => match serde_json::to_string_pretty(&b) {
            Ok(s) => println!("{s}"),
            Err(e) => eprintln!("error: {e}"),
        },
        Err(e) => eprintln!("error: {e}"),
    }
}
