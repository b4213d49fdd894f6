//! Number formatting shared by the ASCII writers: integers without allocation and `f64` in a
//! shortest round-trip form that every target format parses.

use std::io::{self, Write};

/// Writes `value` in decimal, without going through `fmt` (the writers emit millions of ints).
pub(super) fn write_uint<W: Write>(w: &mut W, value: u64) -> io::Result<()> {
    let mut digits = [0u8; 20];
    let mut start = digits.len();
    let mut rest = value;
    loop {
        start -= 1;
        // `rest % 10` is below 10, so the cast cannot truncate.
        digits[start] = b'0' + (rest % 10) as u8;
        rest /= 10;
        if rest == 0 {
            break;
        }
    }
    w.write_all(&digits[start..])
}

/// Writes `value` with the fewest digits that parse back to the same bits.
///
/// Plain decimal (Rust's `Display`) for magnitudes in `[1e-5, 1e16)` and zero; exponent form
/// (`LowerExp`, e.g. `1e-300`) otherwise, so no number is longer than 24 characters (Abaqus
/// limits lines to 256). Both forms are shortest round-trip. Zero keeps its sign (`-0`).
/// Non-finite values come out as `NaN`, `inf`, `-inf`.
pub(super) fn write_float<W: Write>(w: &mut W, value: f64) -> io::Result<()> {
    let magnitude = value.abs();
    if magnitude == 0.0 || (1e-5..1e16).contains(&magnitude) || !magnitude.is_finite() {
        write!(w, "{value}")
    } else {
        write!(w, "{value:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn float_text(value: f64) -> String {
        let mut out = Vec::new();
        write_float(&mut out, value).unwrap();
        String::from_utf8(out).unwrap()
    }

    fn uint_text(value: u64) -> String {
        let mut out = Vec::new();
        write_uint(&mut out, value).unwrap();
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn uint_matches_display() {
        for value in [0, 1, 9, 10, 99, 100, 12345, u64::from(u32::MAX), u64::MAX] {
            assert_eq!(uint_text(value), value.to_string());
        }
    }

    #[test]
    fn float_forms() {
        assert_eq!(float_text(0.0), "0");
        assert_eq!(float_text(-0.0), "-0");
        assert_eq!(float_text(1.0), "1");
        assert_eq!(float_text(0.1 + 0.2), "0.30000000000000004");
        assert_eq!(float_text(1e-7), "1e-7");
        assert_eq!(float_text(1e-300), "1e-300");
        assert_eq!(float_text(-1234.5678901234567), "-1234.5678901234567");
        assert_eq!(float_text(1e16), "1e16");
        assert_eq!(float_text(f64::MAX), "1.7976931348623157e308");
        assert_eq!(float_text(5e-324), "5e-324");
    }

    #[test]
    fn negative_zero_keeps_its_sign() {
        let parsed: f64 = float_text(-0.0).parse().unwrap();
        assert_eq!(parsed.to_bits(), (-0.0f64).to_bits());
    }

    proptest! {
        #[test]
        fn float_round_trips_bit_exact(bits in any::<u64>()) {
            let value = f64::from_bits(bits);
            prop_assume!(value.is_finite());
            let text = float_text(value);
            prop_assert!(text.len() <= 24, "{text} is too long");
            let parsed: f64 = text.parse().unwrap();
            prop_assert_eq!(parsed.to_bits(), bits);
        }
    }
}
