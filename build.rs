//! Embeds the shipped default portfolio (`portfolios/default/portfolio.json`) into the binary
//! when the repository has one, so `tune model` needs no file at run time.

fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("portfolios/default");
    let path = dir.join("portfolio.json");
    // The directory exists (its README says what belongs there): watching a file that does not
    // exist yet would rerun this script, and rebuild the binary, on every build.
    println!("cargo:rerun-if-changed={}", dir.display());
    let out = std::path::Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"))
        .join("default_portfolio.rs");
    let code = if path.exists() {
        format!(
            "pub const DEFAULT_PORTFOLIO: Option<&str> = Some(include_str!({:?}));\n",
            path.display().to_string()
        )
    } else {
        "pub const DEFAULT_PORTFOLIO: Option<&str> = None;\n".to_string()
    };
    std::fs::write(out, code).expect("OUT_DIR is writable");
}
