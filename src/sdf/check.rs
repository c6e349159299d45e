//! The rules a scene value must meet, each with its one error message: the
//! scene's settings, its operators and the table of shapes (whose rows name
//! a rule per key) all check through these, so a rule is written once and
//! reads the same wherever it is broken.

/// A rule on one value of a scene file, a number or a vector of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Check {
    /// Every number finite.
    Finite,
    /// A finite number above 0.
    Positive,
    /// A finite number of at least 0.
    NonNegative,
    /// Finite numbers, each above 0.
    PositiveAll,
    /// Finite numbers, each at least 0.
    NonNegativeAll,
    /// Degrees above 0 and below `max`, or up to it when `inclusive`.
    Degrees {
        /// The largest angle, in degrees.
        max: f32,
        /// Whether `max` itself is allowed.
        inclusive: bool,
    },
    /// A finite vector of non-zero length.
    NonZero,
}

impl Check {
    /// Whether `value` meets the rule; if not, what is wrong with it. The
    /// message is written only on failure: scenes are checked again at
    /// every frame's time.
    pub(crate) fn apply(self, value: &[f32]) -> Result<(), String> {
        if self == Check::NonZero {
            Check::Finite.apply(value)?;
        }
        if self.holds(value) {
            Ok(())
        } else {
            Err(self.message(value))
        }
    }

    fn holds(self, value: &[f32]) -> bool {
        let all = |rule: &dyn Fn(f32) -> bool| value.iter().all(|v| v.is_finite() && rule(*v));
        match self {
            Check::Finite => all(&|_| true),
            Check::Positive | Check::PositiveAll => all(&|v| v > 0.0),
            Check::NonNegative | Check::NonNegativeAll => all(&|v| v >= 0.0),
            Check::Degrees { max, inclusive } => {
                all(&|v| v > 0.0 && (v < max || (inclusive && v == max)))
            }
            Check::NonZero => {
                let length = value.iter().map(|v| v * v).sum::<f32>().sqrt();
                length > 1e-6 && length.is_finite()
            }
        }
    }

    fn message(self, value: &[f32]) -> String {
        let scalar = value.first().copied().unwrap_or(f32::NAN);
        match self {
            Check::Finite => format!("must be finite, got {value:?}"),
            Check::Positive => format!("must be a finite number above 0, got {scalar}"),
            Check::NonNegative => format!("must be a finite number of at least 0, got {scalar}"),
            Check::PositiveAll => format!("must all be finite numbers above 0, got {value:?}"),
            Check::NonNegativeAll => {
                format!("must be finite numbers of at least 0, got {value:?}")
            }
            Check::Degrees { max, inclusive } => {
                let close = if inclusive { ']' } else { ')' };
                format!("must be in (0, {max}{close} degrees, got {scalar}")
            }
            Check::NonZero => "must not be the zero vector".to_owned(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_rule_refuses_what_it_names_and_says_so() {
        let cases: &[(Check, &[f32], Option<&str>)] = &[
            (Check::Finite, &[1.0, -2.0], None),
            (
                Check::Finite,
                &[1.0, f32::INFINITY],
                Some("must be finite, got [1.0, inf]"),
            ),
            (Check::Positive, &[0.5], None),
            (
                Check::Positive,
                &[0.0],
                Some("must be a finite number above 0, got 0"),
            ),
            (
                Check::Positive,
                &[f32::NAN],
                Some("must be a finite number above 0, got NaN"),
            ),
            (Check::NonNegative, &[0.0], None),
            (
                Check::NonNegative,
                &[-1.0],
                Some("must be a finite number of at least 0, got -1"),
            ),
            (Check::PositiveAll, &[1.0, 2.0, 3.0], None),
            (
                Check::PositiveAll,
                &[1.0, 0.0, 3.0],
                Some("must all be finite numbers above 0, got [1.0, 0.0, 3.0]"),
            ),
            (Check::NonNegativeAll, &[0.0, 0.0, 1.0], None),
            (
                Check::NonNegativeAll,
                &[0.0, -0.5, 1.0],
                Some("must be finite numbers of at least 0, got [0.0, -0.5, 1.0]"),
            ),
            (
                Check::Degrees {
                    max: 360.0,
                    inclusive: true,
                },
                &[360.0],
                None,
            ),
            (
                Check::Degrees {
                    max: 360.0,
                    inclusive: true,
                },
                &[0.0],
                Some("must be in (0, 360] degrees, got 0"),
            ),
            (
                Check::Degrees {
                    max: 90.0,
                    inclusive: false,
                },
                &[89.9],
                None,
            ),
            (
                Check::Degrees {
                    max: 90.0,
                    inclusive: false,
                },
                &[90.0],
                Some("must be in (0, 90) degrees, got 90"),
            ),
            (Check::NonZero, &[0.0, 1e-3, 0.0], None),
            (
                Check::NonZero,
                &[0.0, 0.0, 0.0],
                Some("must not be the zero vector"),
            ),
            (
                Check::NonZero,
                &[f32::NAN, 1.0, 0.0],
                Some("must be finite, got [NaN, 1.0, 0.0]"),
            ),
        ];
        for (check, value, expected) in cases {
            assert_eq!(
                check.apply(value).err().as_deref(),
                *expected,
                "{check:?} on {value:?}"
            );
        }
    }
}
