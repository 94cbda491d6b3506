//! Numbers as people read them: Rust's `Display` writes 1e300 with 301 digits and `{:.6}` pads
//! 1e-12 to zeros, so every number a message or table shows goes through here.

/// Whether `x` reads better with an exponent: outside 1e-4 ≤ |x| < 1e9.
fn wants_exponent(x: f64) -> bool {
    x != 0.0 && x.is_finite() && !(1e-4..1e9).contains(&x.abs())
}

/// Shortest round-trip form, with an exponent outside 1e-4 ≤ |x| < 1e9 (`1e300`, `2.5e-7`).
pub fn short(x: f64) -> String {
    if wants_exponent(x) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Six decimals (scores and costs in tables), with an exponent where that would hide the value
/// or run long.
pub fn fixed6(x: f64) -> String {
    if wants_exponent(x) {
        format!("{x:.6e}")
    } else {
        format!("{x:.6}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_and_small_numbers_take_an_exponent() {
        assert_eq!(short(1e300), "1e300");
        assert_eq!(short(-1e308), "-1e308");
        assert_eq!(short(2.5e-7), "2.5e-7");
        assert_eq!(short(0.05), "0.05");
        assert_eq!(short(123456.5), "123456.5");
        assert_eq!(short(0.0), "0");
        assert_eq!(short(f64::INFINITY), "inf");
        assert_eq!(short(f64::NAN), "NaN");
        assert_eq!(fixed6(-1e308), "-1.000000e308");
        assert_eq!(fixed6(0.123456789), "0.123457");
        assert_eq!(fixed6(1e-12), "1.000000e-12");
        assert_eq!(fixed6(0.0), "0.000000");
    }
}
