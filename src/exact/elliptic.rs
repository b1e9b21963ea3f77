//! The complete elliptic integral of the first kind, K(m) = ∫₀^{π/2} dθ / √(1 − m sin²θ), of
//! parameter m (not modulus k = √m), by the arithmetic-geometric mean:
//! K(m) = π / (2·AGM(1, √(1 − m))).
//!
//! The AGM converges quadratically, so a handful of steps reach full f64 precision for every
//! m < 1; K(1) is infinite and K is not real for m > 1.

use std::f64::consts::FRAC_PI_2;

/// K(m) for m < 1 (infinite at m = 1, NaN above or for NaN).
pub fn k(m: f64) -> f64 {
    if m.is_nan() || m > 1.0 {
        return f64::NAN;
    }
    if m == 1.0 {
        return f64::INFINITY;
    }
    FRAC_PI_2 / agm(1.0, (1.0 - m).sqrt())
}

/// The arithmetic-geometric mean of two non-negative numbers.
pub fn agm(mut a: f64, mut b: f64) -> f64 {
    // Quadratic convergence: the relative gap squares each step, so 64 steps are far more than
    // any f64 input needs; the loop stops once the means agree to rounding.
    for _ in 0..64 {
        if (a - b).abs() <= 4.0 * f64::EPSILON * a {
            break;
        }
        let (an, bn) = (0.5 * (a + b), (a * b).sqrt());
        a = an;
        b = bn;
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k_matches_known_values() {
        for (m, want) in [
            (0.0, FRAC_PI_2),
            (0.25, 1.6857503548125961),
            (0.5, 1.8540746773013719),
            (0.75, 2.1565156474996432),
        ] {
            assert!((k(m) - want).abs() < 4e-16 * want, "K({m}) = {} vs {want}", k(m));
        }
    }

    #[test]
    fn k_at_and_past_one_and_for_negative_parameters() {
        assert_eq!(k(1.0), f64::INFINITY);
        assert!(k(1.5).is_nan());
        // K(−1) = 1.3110287771460599 (a Landen-transformed value, tabulated).
        assert!((k(-1.0) - 1.3110287771460599).abs() < 1e-15);
    }
}
