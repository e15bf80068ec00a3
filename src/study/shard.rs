//! `--shard I/N`: the deterministic slice I (0 ≤ I < N) of a study's runs — every run whose
//! index is I modulo N, so each shard gets an even share of cheap and expensive runs.

use serde::{Deserialize, Serialize};

use super::grid::StudyError;

/// Most shards.
pub const MAX_SHARDS: usize = 1_000_000;

/// One slice of a study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This slice, 0 ≤ index < count.
    pub index: usize,
    /// Number of slices.
    pub count: usize,
}

impl Shard {
    /// Parses `I/N`.
    pub fn parse(s: &str) -> Result<Self, StudyError> {
        let bad = || {
            StudyError::new(
                "shard",
                format!("{s:?}: expected I/N with 0 ≤ I < N ≤ {MAX_SHARDS} (I counts from 0)"),
            )
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || count > MAX_SHARDS || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }

    /// The run indices of this slice of a study of `runs` runs, ascending.
    pub fn indices(&self, runs: usize) -> impl Iterator<Item = usize> + use<> {
        (self.index..runs).step_by(self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_runs() {
        let n = 4;
        let mut all: Vec<usize> = (0..n)
            .flat_map(|i| Shard { index: i, count: n }.indices(10))
            .collect();
        all.sort();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        assert_eq!(Shard::parse("1/4").unwrap(), Shard { index: 1, count: 4 });
        for s in ["4/4", "1", "a/2", "0/0", "-1/3"] {
            assert_eq!(Shard::parse(s).unwrap_err().field, "shard", "{s}");
        }
    }
}
