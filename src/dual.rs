//! A scalar trait over `f64` and forward-mode dual numbers, so that the one adjoint gradient
//! pass, evaluated on dual numbers, yields exact Hessian-vector products (forward over reverse).

use std::ops::{Add, AddAssign, Mul, Neg, Sub};

/// The operations the rollout and its adjoint need.
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self> + AddAssign
{
    /// A constant.
    fn cst(v: f64) -> Self;
    /// `(sin x, cos x)`.
    fn sin_cos(self) -> (Self, Self);
    /// Multiplies by a plain number.
    fn scale(self, s: f64) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
    #[inline(always)]
    fn scale(self, s: f64) -> Self {
        self * s
    }
}

/// `re + du·ε` with ε² = 0.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Dual {
    /// Value.
    pub re: f64,
    /// Directional derivative.
    pub du: f64,
}

impl Add for Dual {
    type Output = Dual;
    #[inline(always)]
    fn add(self, o: Dual) -> Dual {
        Dual {
            re: self.re + o.re,
            du: self.du + o.du,
        }
    }
}
impl Sub for Dual {
    type Output = Dual;
    #[inline(always)]
    fn sub(self, o: Dual) -> Dual {
        Dual {
            re: self.re - o.re,
            du: self.du - o.du,
        }
    }
}
impl Mul for Dual {
    type Output = Dual;
    #[inline(always)]
    fn mul(self, o: Dual) -> Dual {
        Dual {
            re: self.re * o.re,
            du: self.re * o.du + self.du * o.re,
        }
    }
}
impl Neg for Dual {
    type Output = Dual;
    #[inline(always)]
    fn neg(self) -> Dual {
        Dual {
            re: -self.re,
            du: -self.du,
        }
    }
}
impl AddAssign for Dual {
    #[inline(always)]
    fn add_assign(&mut self, o: Dual) {
        self.re += o.re;
        self.du += o.du;
    }
}

impl Real for Dual {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        Dual { re: v, du: 0.0 }
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (
            Dual {
                re: s,
                du: c * self.du,
            },
            Dual {
                re: c,
                du: -s * self.du,
            },
        )
    }
    #[inline(always)]
    fn scale(self, s: f64) -> Self {
        Dual {
            re: self.re * s,
            du: self.du * s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Dual, Real};

    fn d(re: f64, du: f64) -> Dual {
        Dual { re, du }
    }

    /// The arithmetic of a + bε with ε² = 0, by hand.
    #[test]
    fn dual_arithmetic_by_hand() {
        let (x, y) = (d(2.0, 3.0), d(-0.5, 4.0));
        assert_eq!(x + y, d(1.5, 7.0));
        assert_eq!(x - y, d(2.5, -1.0));
        // (2 + 3ε)(−0.5 + 4ε) = −1 + (8 − 1.5)ε
        assert_eq!(x * y, d(-1.0, 6.5));
        assert_eq!(-x, d(-2.0, -3.0));
        assert_eq!(x.scale(-2.0), d(-4.0, -6.0));
        let mut z = x;
        z += y;
        assert_eq!(z, d(1.5, 7.0));
        assert_eq!(Dual::cst(1.25), d(1.25, 0.0));
        assert_eq!(<f64 as Real>::cst(1.25), 1.25);
        assert_eq!(<f64 as Real>::scale(3.0, -2.0), -6.0);
        // sin(a + bε) = sin a + b cos a ε, cos(a + bε) = cos a − b sin a ε
        let (s, c) = d(0.3, 2.0).sin_cos();
        assert_eq!(s, d(0.3_f64.sin(), 2.0 * 0.3_f64.cos()));
        assert_eq!(c, d(0.3_f64.cos(), -2.0 * 0.3_f64.sin()));
        assert_eq!(<f64 as Real>::sin_cos(0.3), 0.3_f64.sin_cos());
    }
}
