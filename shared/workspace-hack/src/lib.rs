//! The workspace hack (kept by `cargo hakari`, see `regenerate.sh`): no code, only a dependency
//! list that turns on, for every crate the workspace uses, the union of the features the whole
//! workspace asks for (tests and dev-dependencies included). The root package depends on it, so
//! `cargo run --release -- demo` builds every dependency exactly as `cargo test --workspace
//! --release` does, and the second command reuses the first one's build.
