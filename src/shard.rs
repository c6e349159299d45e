//! Splitting a frame range between the machines of a render farm. Shard I
//! of N gets the frames whose position k in the range has k mod N == I:
//! interleaved, not in contiguous blocks, because the cost of an animation's
//! frames usually changes smoothly over time, so each shard gets a similar
//! mix of cheap and expensive frames and the shards finish at about the same
//! time. Shards are 0-based like Kubernetes' `JOB_COMPLETION_INDEX`. With
//! `auto` the shard comes from the scheduler's environment: a Slurm job
//! array, or else a Kubernetes Indexed Job.

use std::fmt;
use std::str::FromStr;

/// One part of N: `index` in `0..count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard's position, 0-based.
    pub index: u32,
    /// How many shards share the range, at least 1.
    pub count: u32,
}

/// `--shard` as written: a fixed `I/N`, or `auto` from the environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardSpec {
    /// `I/N`.
    Fixed(Shard),
    /// `auto`: [`Shard::from_env`].
    Auto,
}

/// Why a shard could not be worked out; each names the value or variable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// The text is neither `I/N` nor `auto`; the text.
    #[error("expected I/N (0 <= I < N, e.g. 0/4) or auto, got {0:?}")]
    Syntax(String),
    /// `I/N` with I >= N.
    #[error("index {index} is not below the shard count {count} (shards are 0-based: 0..{count})")]
    IndexOutOfRange {
        /// I.
        index: u32,
        /// N.
        count: u32,
    },
    /// N = 0, given or from the scheduler.
    #[error("the shard count must be at least 1")]
    ZeroCount,
    /// `SLURM_ARRAY_TASK_STEP` is 0.
    #[error("SLURM_ARRAY_TASK_STEP=0: an array's step is at least 1")]
    ZeroStep,
    /// A scheduler variable that does not parse as a `u32`.
    #[error("{variable}={value:?} is not a whole number")]
    NotANumber {
        /// The environment variable.
        variable: &'static str,
        /// Its value.
        value: String,
    },
    /// A Slurm array variable without its companions.
    #[error("{variable} is set but {missing} is not; is this a Slurm job array?")]
    MissingVariable {
        /// The variable that is set.
        variable: &'static str,
        /// The one that is not.
        missing: &'static str,
    },
    /// A Slurm task id outside the array's `min + k * step` grid.
    #[error("SLURM_ARRAY_TASK_ID={id} is not SLURM_ARRAY_TASK_MIN={min} plus a multiple of SLURM_ARRAY_TASK_STEP={step}")]
    OffGrid {
        /// `SLURM_ARRAY_TASK_ID`.
        id: u32,
        /// `SLURM_ARRAY_TASK_MIN`.
        min: u32,
        /// `SLURM_ARRAY_TASK_STEP`.
        step: u32,
    },
    /// The scheduler's index is not below the shard count.
    #[error("{variable}={index} is not below the shard count {count}")]
    VariableOutOfRange {
        /// The variable the index came from.
        variable: &'static str,
        /// The 0-based index it gives.
        index: u32,
        /// The shard count.
        count: u32,
    },
    /// The count given disagrees with the Slurm array's.
    #[error("--shard-count {given} disagrees with SLURM_ARRAY_TASK_COUNT={slurm}")]
    CountMismatch {
        /// The count given.
        given: u32,
        /// `SLURM_ARRAY_TASK_COUNT`.
        slurm: u32,
    },
    /// A Kubernetes Indexed Job, whose completions only the caller can give.
    #[error("JOB_COMPLETION_INDEX is set (a Kubernetes Indexed Job) but the shard count is not: add --shard-count with the Job's completions")]
    CountRequired,
    /// Neither scheduler's variables are set.
    #[error("found neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor JOB_COMPLETION_INDEX (a Kubernetes Indexed Job); use --shard I/N elsewhere")]
    NoScheduler,
}

impl Shard {
    /// Shard `index` of `count`; fails with [`ShardError::ZeroCount`] or
    /// [`ShardError::IndexOutOfRange`].
    pub fn new(index: u32, count: u32) -> Result<Self, ShardError> {
        if count == 0 {
            return Err(ShardError::ZeroCount);
        }
        if index >= count {
            return Err(ShardError::IndexOutOfRange { index, count });
        }
        Ok(Self { index, count })
    }

    /// Whether the item at position `position` of the range is this shard's.
    pub fn owns(&self, position: usize) -> bool {
        position % self.count as usize == self.index as usize
    }

    /// This shard's items of `items`, in order.
    pub fn select<T>(&self, items: impl IntoIterator<Item = T>) -> Vec<T> {
        items
            .into_iter()
            .enumerate()
            .filter(|(position, _)| self.owns(*position))
            .map(|(_, item)| item)
            .collect()
    }

    /// The shard the scheduler gave this process: a Slurm job array
    /// (`SLURM_ARRAY_TASK_ID`, `_MIN`, `_COUNT`, and `_STEP` when set), or
    /// else a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`, whose count
    /// only the Job knows, so `count` must give it). `lookup` reads one
    /// environment variable.
    pub fn from_env(
        lookup: impl Fn(&str) -> Option<String>,
        count: Option<u32>,
    ) -> Result<Self, ShardError> {
        let number = |variable: &'static str| -> Result<Option<u32>, ShardError> {
            lookup(variable)
                .map(|value| {
                    value
                        .trim()
                        .parse::<u32>()
                        .map_err(|_| ShardError::NotANumber { variable, value })
                })
                .transpose()
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let required = |missing: &'static str| -> Result<u32, ShardError> {
                number(missing)?.ok_or(ShardError::MissingVariable {
                    variable: "SLURM_ARRAY_TASK_ID",
                    missing,
                })
            };
            let min = required("SLURM_ARRAY_TASK_MIN")?;
            let slurm_count = required("SLURM_ARRAY_TASK_COUNT")?;
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1);
            if step == 0 {
                return Err(ShardError::ZeroStep);
            }
            if let Some(given) = count.filter(|&given| given != slurm_count) {
                return Err(ShardError::CountMismatch {
                    given,
                    slurm: slurm_count,
                });
            }
            if id < min || (id - min) % step != 0 {
                return Err(ShardError::OffGrid { id, min, step });
            }
            let index = (id - min) / step;
            if slurm_count == 0 {
                return Err(ShardError::ZeroCount);
            }
            if index >= slurm_count {
                return Err(ShardError::VariableOutOfRange {
                    variable: "SLURM_ARRAY_TASK_ID",
                    index,
                    count: slurm_count,
                });
            }
            return Shard::new(index, slurm_count);
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = count.ok_or(ShardError::CountRequired)?;
            if count == 0 {
                return Err(ShardError::ZeroCount);
            }
            if index >= count {
                return Err(ShardError::VariableOutOfRange {
                    variable: "JOB_COMPLETION_INDEX",
                    index,
                    count,
                });
            }
            return Shard::new(index, count);
        }
        Err(ShardError::NoScheduler)
    }
}

impl ShardSpec {
    /// The shard this process renders; `auto` reads the environment through `lookup`.
    pub fn resolve(
        self,
        lookup: impl Fn(&str) -> Option<String>,
        count: Option<u32>,
    ) -> Result<Shard, ShardError> {
        match self {
            ShardSpec::Fixed(shard) => Ok(shard),
            ShardSpec::Auto => Shard::from_env(lookup, count),
        }
    }
}

impl FromStr for ShardSpec {
    type Err = ShardError;

    /// `I/N` or `auto`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let text = text.trim();
        if text == "auto" {
            return Ok(ShardSpec::Auto);
        }
        let syntax = || ShardError::Syntax(text.to_owned());
        let (index, count) = text.split_once('/').ok_or_else(syntax)?;
        let index = index.trim().parse::<u32>().map_err(|_| syntax())?;
        let count = count.trim().parse::<u32>().map_err(|_| syntax())?;
        Shard::new(index, count).map(ShardSpec::Fixed)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let map: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |name| map.get(name).cloned()
    }

    #[test]
    fn parses_fixed_and_auto() {
        assert_eq!(
            "2/5".parse::<ShardSpec>(),
            Ok(ShardSpec::Fixed(Shard { index: 2, count: 5 }))
        );
        assert_eq!(
            " 0 / 1 ".parse::<ShardSpec>(),
            Ok(ShardSpec::Fixed(Shard { index: 0, count: 1 }))
        );
        assert_eq!("auto".parse::<ShardSpec>(), Ok(ShardSpec::Auto));
        assert_eq!(
            "5/5".parse::<ShardSpec>(),
            Err(ShardError::IndexOutOfRange { index: 5, count: 5 })
        );
        assert_eq!("0/0".parse::<ShardSpec>(), Err(ShardError::ZeroCount));
        for bad in ["", "3", "1/", "/4", "-1/4", "a/b", "1/2/3", "Auto"] {
            assert_eq!(
                bad.parse::<ShardSpec>(),
                Err(ShardError::Syntax(bad.trim().to_owned())),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn shards_interleave_and_cover_every_frame_once() {
        let frames: Vec<u32> = (10..18).collect();
        let shards: Vec<Vec<u32>> = (0..3)
            .map(|i| Shard::new(i, 3).unwrap().select(frames.iter().copied()))
            .collect();
        assert_eq!(shards[0], [10, 13, 16]);
        assert_eq!(shards[1], [11, 14, 17]);
        assert_eq!(shards[2], [12, 15]);
        let mut all: Vec<u32> = shards.concat();
        all.sort();
        assert_eq!(all, frames);
        // More shards than frames: the extra shards get nothing.
        assert!(Shard::new(4, 5).unwrap().select(0..3).is_empty());
        assert_eq!(Shard::new(0, 1).unwrap().select(0..3), [0, 1, 2]);
    }

    #[test]
    fn slurm_arrays() {
        let shard = |pairs: &[(&str, &str)], count| Shard::from_env(env(pairs), count);
        let array = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        assert_eq!(shard(&array, None), Ok(Shard { index: 3, count: 4 }));
        assert_eq!(shard(&array, Some(4)), Ok(Shard { index: 3, count: 4 }));
        assert_eq!(
            shard(&array, Some(5)),
            Err(ShardError::CountMismatch { given: 5, slurm: 4 })
        );
        // --array=1-9:2 gives tasks 1, 3, 5, 7, 9: task 7 is index 3 of 5.
        let stepped = [
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ];
        assert_eq!(shard(&stepped, None), Ok(Shard { index: 3, count: 5 }));
        let off_grid = [
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ];
        assert_eq!(
            shard(&off_grid, None),
            Err(ShardError::OffGrid {
                id: 4,
                min: 1,
                step: 2
            })
        );
        let past = [
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        let err = shard(&past, None).unwrap_err();
        assert_eq!(
            err,
            ShardError::VariableOutOfRange {
                variable: "SLURM_ARRAY_TASK_ID",
                index: 4,
                count: 4
            }
        );
        assert!(err.to_string().contains("SLURM_ARRAY_TASK_ID=4"), "{err}");
        let missing = shard(&[("SLURM_ARRAY_TASK_ID", "1")], None).unwrap_err();
        assert!(
            missing.to_string().contains("SLURM_ARRAY_TASK_MIN"),
            "{missing}"
        );
        let garbled = shard(
            &[("SLURM_ARRAY_TASK_ID", "x"), ("JOB_COMPLETION_INDEX", "0")],
            Some(2),
        )
        .unwrap_err();
        assert!(
            garbled.to_string().contains("SLURM_ARRAY_TASK_ID=\"x\""),
            "{garbled}"
        );
    }

    #[test]
    fn kubernetes_indexed_jobs() {
        let shard = |pairs: &[(&str, &str)], count| Shard::from_env(env(pairs), count);
        let job = [("JOB_COMPLETION_INDEX", "2")];
        assert_eq!(shard(&job, Some(3)), Ok(Shard { index: 2, count: 3 }));
        assert_eq!(shard(&job, None), Err(ShardError::CountRequired));
        let err = shard(&job, Some(2)).unwrap_err();
        assert!(err.to_string().contains("JOB_COMPLETION_INDEX=2"), "{err}");
        assert_eq!(shard(&job, Some(0)), Err(ShardError::ZeroCount));
        assert_eq!(shard(&[], Some(3)), Err(ShardError::NoScheduler));
        assert!(ShardError::NoScheduler
            .to_string()
            .contains("SLURM_ARRAY_TASK_ID"));
        assert_eq!(
            ShardSpec::Fixed(Shard { index: 1, count: 2 }).resolve(env(&job), None),
            Ok(Shard { index: 1, count: 2 })
        );
    }
}
