//! Fast, deterministic number formatting for the atom writers: fixed-point decimals by
//! integer arithmetic (no float formatting machinery per number), and PDB's hybrid-36.

/// Appends `x` with exactly `decimals` digits after the point (at most 9), as C's
/// `%.{decimals}f` prints it, except that a value rounding to zero has no minus sign.
#[inline]
pub fn push_fixed(buf: &mut Vec<u8>, x: f64, decimals: u32) {
    debug_assert!(decimals <= 9);
    let scale = 10u64.pow(decimals);
    let scaled = (x.abs() * scale as f64).round();
    if !scaled.is_finite() || scaled >= 9.0e18 {
        // Out of the fast path's range: let the standard formatter do it.
        buf.extend_from_slice(format!("{x:.prec$}", prec = decimals as usize).as_bytes());
        return;
    }
    let scaled = scaled as u64;
    if x.is_sign_negative() && scaled != 0 {
        buf.push(b'-');
    }
    let mut ibuf = itoa::Buffer::new();
    buf.extend_from_slice(ibuf.format(scaled / scale).as_bytes());
    if decimals > 0 {
        buf.push(b'.');
        let frac = scaled % scale;
        let digits = ibuf.format(frac).as_bytes();
        buf.extend(std::iter::repeat_n(b'0', decimals as usize - digits.len()));
        buf.extend_from_slice(digits);
    }
}

/// Appends `x` right-aligned in `width` columns with `decimals` decimals (`%{width}.{decimals}f`).
pub fn push_fixed_width(buf: &mut Vec<u8>, x: f64, width: usize, decimals: u32) {
    let start = buf.len();
    push_fixed(buf, x, decimals);
    let len = buf.len() - start;
    if len < width {
        buf.splice(start..start, std::iter::repeat_n(b' ', width - len));
    }
}

/// Appends an unsigned integer.
#[inline]
pub fn push_int(buf: &mut Vec<u8>, n: u64) {
    buf.extend_from_slice(itoa::Buffer::new().format(n).as_bytes());
}

/// PDB's hybrid-36 encoding of `value` in `width` columns (5 for atom serials, 4 for residue
/// numbers): decimal up to 10^width − 1, then upper-case base 36 starting at "A000…", then
/// lower-case. `None` past the range.
pub fn hybrid36(value: u64, width: u32) -> Option<String> {
    let decimal_limit = 10u64.pow(width);
    if value < decimal_limit {
        return Some(format!("{value:>w$}", w = width as usize));
    }
    let block = 26 * 36u64.pow(width - 1);
    let offset = 10 * 36u64.pow(width - 1);
    let mut v = value - decimal_limit;
    let digits: &[u8] = if v < block {
        b"0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ"
    } else {
        v -= block;
        if v >= block {
            return None;
        }
        b"0123456789abcdefghijklmnopqrstuvwxyz"
    };
    let mut n = v + offset;
    let mut out = vec![b'0'; width as usize];
    for slot in out.iter_mut().rev() {
        *slot = digits[(n % 36) as usize];
        n /= 36;
    }
    String::from_utf8(out).ok()
}

/// Decodes hybrid-36 (for readers and tests).
pub fn hybrid36_decode(s: &str, width: u32) -> Option<u64> {
    let t = s.trim();
    if t.is_empty() {
        return None;
    }
    if t.bytes().all(|b| b.is_ascii_digit()) {
        return t.parse().ok();
    }
    let upper = t.as_bytes()[0].is_ascii_uppercase();
    let mut n = 0u64;
    for b in t.bytes() {
        let d = match b {
            b'0'..=b'9' => b - b'0',
            b'A'..=b'Z' if upper => b - b'A' + 10,
            b'a'..=b'z' if !upper => b - b'a' + 10,
            _ => return None,
        } as u64;
        n = n * 36 + d;
    }
    let block = 26 * 36u64.pow(width - 1);
    let v = n.checked_sub(10 * 36u64.pow(width - 1))? + 10u64.pow(width);
    Some(if upper { v } else { v + block })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_matches_the_standard_formatter() {
        let mut s = 0x2545f4914f6cdd1du64;
        for _ in 0..20000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let x = ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2000.0;
            let x = (x * 1e6).round() / 1e6 + 1e-8; // away from ties, which the two round differently
            for d in [0, 3, 6] {
                let mut b = Vec::new();
                push_fixed(&mut b, x, d);
                let want = format!("{x:.p$}", p = d as usize);
                // A value that rounds to zero prints without the sign `format!` keeps.
                let zero = want.trim_start_matches('-').bytes().all(|c| c == b'0' || c == b'.');
                assert_eq!(
                    String::from_utf8(b).unwrap(),
                    if zero { want.trim_start_matches('-') } else { &want }
                );
            }
        }
        let mut b = Vec::new();
        push_fixed(&mut b, -0.0000001, 6);
        assert_eq!(b, b"0.000000");
        let mut b = Vec::new();
        push_fixed_width(&mut b, -3.14213, 8, 3);
        assert_eq!(b, b"  -3.142");
    }

    #[test]
    fn hybrid36_follows_the_pdb_convention() {
        assert_eq!(hybrid36(99_999, 5).unwrap(), "99999");
        assert_eq!(hybrid36(100_000, 5).unwrap(), "A0000");
        assert_eq!(hybrid36(100_001, 5).unwrap(), "A0001");
        assert_eq!(hybrid36(100_000 + 26 * 36u64.pow(4) - 1, 5).unwrap(), "ZZZZZ");
        assert_eq!(hybrid36(100_000 + 26 * 36u64.pow(4), 5).unwrap(), "a0000");
        assert_eq!(hybrid36(10_000, 4).unwrap(), "A000");
        assert!(hybrid36(100_000 + 2 * 26 * 36u64.pow(4), 5).is_none());
        for v in [0, 5, 99_999, 100_000, 1_000_000, 43_770_015, 60_000_000] {
            assert_eq!(hybrid36_decode(&hybrid36(v, 5).unwrap(), 5), Some(v));
        }
    }
}
