//! A small complex number type in f64 for the Weierstrass integrals of [`super::weierstrass`].
//!
//! Only what the integrals need: field operations (also mixed with f64), conjugate, modulus,
//! argument, the principal square root, exp, cis and integer powers. The principal branches
//! are those of the standard library's real functions: `arg` in (−π, π], `sqrt` with a
//! non-negative real part and its cut along the negative real axis.

use std::fmt;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A complex number re + i·im.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Complex {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

/// The imaginary unit.
pub const I: Complex = Complex { re: 0.0, im: 1.0 };

impl Complex {
    /// re + i·im.
    pub const fn new(re: f64, im: f64) -> Self {
        Complex { re, im }
    }

    /// The real number x.
    pub const fn real(x: f64) -> Self {
        Complex { re: x, im: 0.0 }
    }

    /// e^{iθ} = cos θ + i sin θ.
    pub fn cis(theta: f64) -> Self {
        let (s, c) = theta.sin_cos();
        Complex { re: c, im: s }
    }

    /// r·e^{iθ}.
    pub fn from_polar(r: f64, theta: f64) -> Self {
        Complex::cis(theta) * r
    }

    /// The complex conjugate re − i·im.
    pub fn conj(self) -> Self {
        Complex {
            re: self.re,
            im: -self.im,
        }
    }

    /// The squared modulus re² + im².
    pub fn norm(self) -> f64 {
        self.re * self.re + self.im * self.im
    }

    /// The modulus |z|, without overflow for large parts.
    pub fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }

    /// The principal argument, in (−π, π].
    pub fn arg(self) -> f64 {
        self.im.atan2(self.re)
    }

    /// The principal square root: real part ≥ 0, cut along the negative real axis (where the
    /// sign of a zero imaginary part picks the side, as atan2 does).
    pub fn sqrt(self) -> Self {
        let r = self.abs();
        if r == 0.0 {
            return Complex::real(0.0);
        }
        // The half-angle formulas, each in the form that does not cancel.
        if self.re >= 0.0 {
            let t = (0.5 * (r + self.re)).sqrt();
            Complex::new(t, 0.5 * self.im / t)
        } else {
            let t = (0.5 * (r - self.re)).sqrt();
            Complex::new(0.5 * self.im.abs() / t, t.copysign(self.im))
        }
    }

    /// e^z.
    pub fn exp(self) -> Self {
        Complex::cis(self.im) * self.re.exp()
    }

    /// zⁿ by repeated squaring; negative n gives 1/z^|n|.
    pub fn powi(self, n: i32) -> Self {
        let mut base = if n < 0 { Complex::real(1.0) / self } else { self };
        let mut k = n.unsigned_abs();
        let mut acc = Complex::real(1.0);
        while k > 0 {
            if k & 1 == 1 {
                acc *= base;
            }
            base *= base;
            k >>= 1;
        }
        acc
    }

    /// Whether both parts are finite.
    pub fn is_finite(self) -> bool {
        self.re.is_finite() && self.im.is_finite()
    }
}

impl fmt::Display for Complex {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{:+}i", self.re, self.im)
    }
}

impl From<f64> for Complex {
    fn from(x: f64) -> Self {
        Complex::real(x)
    }
}

impl Add for Complex {
    type Output = Complex;
    fn add(self, o: Complex) -> Complex {
        Complex::new(self.re + o.re, self.im + o.im)
    }
}

impl Sub for Complex {
    type Output = Complex;
    fn sub(self, o: Complex) -> Complex {
        Complex::new(self.re - o.re, self.im - o.im)
    }
}

impl Mul for Complex {
    type Output = Complex;
    fn mul(self, o: Complex) -> Complex {
        Complex::new(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
    }
}

impl Div for Complex {
    type Output = Complex;
    /// Smith's algorithm, which avoids overflow of |o|² for large divisors.
    fn div(self, o: Complex) -> Complex {
        if o.re.abs() >= o.im.abs() {
            let r = o.im / o.re;
            let d = o.re + o.im * r;
            Complex::new((self.re + self.im * r) / d, (self.im - self.re * r) / d)
        } else {
            let r = o.re / o.im;
            let d = o.re * r + o.im;
            Complex::new((self.re * r + self.im) / d, (self.im * r - self.re) / d)
        }
    }
}

impl Neg for Complex {
    type Output = Complex;
    fn neg(self) -> Complex {
        Complex::new(-self.re, -self.im)
    }
}

impl Add<f64> for Complex {
    type Output = Complex;
    fn add(self, x: f64) -> Complex {
        Complex::new(self.re + x, self.im)
    }
}

impl Sub<f64> for Complex {
    type Output = Complex;
    fn sub(self, x: f64) -> Complex {
        Complex::new(self.re - x, self.im)
    }
}

impl Mul<f64> for Complex {
    type Output = Complex;
    fn mul(self, x: f64) -> Complex {
        Complex::new(self.re * x, self.im * x)
    }
}

impl Div<f64> for Complex {
    type Output = Complex;
    fn div(self, x: f64) -> Complex {
        Complex::new(self.re / x, self.im / x)
    }
}

impl Add<Complex> for f64 {
    type Output = Complex;
    fn add(self, z: Complex) -> Complex {
        z + self
    }
}

impl Sub<Complex> for f64 {
    type Output = Complex;
    fn sub(self, z: Complex) -> Complex {
        Complex::new(self - z.re, -z.im)
    }
}

impl Mul<Complex> for f64 {
    type Output = Complex;
    fn mul(self, z: Complex) -> Complex {
        z * self
    }
}

impl Div<Complex> for f64 {
    type Output = Complex;
    fn div(self, z: Complex) -> Complex {
        Complex::real(self) / z
    }
}

impl AddAssign for Complex {
    fn add_assign(&mut self, o: Complex) {
        *self = *self + o;
    }
}

impl SubAssign for Complex {
    fn sub_assign(&mut self, o: Complex) {
        *self = *self - o;
    }
}

impl MulAssign for Complex {
    fn mul_assign(&mut self, o: Complex) {
        *self = *self * o;
    }
}

impl MulAssign<f64> for Complex {
    fn mul_assign(&mut self, x: f64) {
        *self = *self * x;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Complex, b: Complex, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn field_operations_agree_with_hand_values() {
        let a = Complex::new(1.5, -2.0);
        let b = Complex::new(-0.5, 3.0);
        assert_eq!(a + b, Complex::new(1.0, 1.0));
        assert_eq!(a - b, Complex::new(2.0, -5.0));
        assert_eq!(a * b, Complex::new(5.25, 5.5));
        assert!(close((a / b) * b, a, 1e-15));
        // |divisor|² would overflow; Smith's algorithm does not form it.
        assert!(close(
            Complex::new(3e300, 1e300) / Complex::new(1e300, 1e300),
            Complex::new(2.0, -1.0),
            1e-15
        ));
        assert_eq!(-a, Complex::new(-1.5, 2.0));
        assert_eq!(2.0 * a, a * 2.0);
        assert_eq!(1.0 - a, Complex::new(-0.5, 2.0));
        assert_eq!(a.conj(), Complex::new(1.5, 2.0));
        assert_eq!(Complex::new(3.0, 4.0).abs(), 5.0);
        assert_eq!(Complex::new(3.0, 4.0).norm(), 25.0);
    }

    #[test]
    fn sqrt_is_principal_and_squares_back() {
        for &(re, im) in &[
            (4.0, 0.0),
            (-4.0, 0.0),
            (-4.0, -0.0),
            (0.0, 2.0),
            (-1.0, 1e-12),
            (3.0, -4.0),
            (-1e-8, -5.0),
        ] {
            let z = Complex::new(re, im);
            let r = z.sqrt();
            assert!(r.re >= 0.0, "{z}");
            assert!(close(r * r, z, 1e-14 * z.abs().max(1.0)), "{z}: {r}");
        }
        assert_eq!(Complex::new(-4.0, 0.0).sqrt(), Complex::new(0.0, 2.0));
        assert_eq!(Complex::new(-4.0, -0.0).sqrt(), Complex::new(0.0, -2.0));
    }

    #[test]
    fn exp_cis_arg_and_powers() {
        let z = Complex::new(0.3, 1.2);
        assert!(close(z.exp(), Complex::from_polar(0.3_f64.exp(), 1.2), 1e-15));
        assert!((Complex::cis(2.5).arg() - 2.5).abs() < 1e-15);
        assert!((Complex::new(-1.0, 0.0).arg() - std::f64::consts::PI).abs() < 1e-15);
        assert!(close(I.powi(4), Complex::real(1.0), 0.0));
        assert!(close(z.powi(5), z * z * z * z * z, 1e-14));
        assert!(close(z.powi(-3) * z.powi(3), Complex::real(1.0), 1e-14));
        assert_eq!(z.powi(0), Complex::real(1.0));
    }
}
