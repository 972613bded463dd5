//! How a filter's state vector is laid out: named blocks of consecutive states, each defined
//! once (after PX4 EKF2's generated `State::` index-and-dimension entries). A filter declares its
//! blocks in order — `POSITION = Block::first(2)`, `HEADING = POSITION.then(1)`, … — and every
//! Jacobian, reset, test and health report reads indices from them.

use std::ops::Range;

/// A block of the state vector: its first index and its dimension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Block {
    /// Index of the block's first state.
    pub idx: usize,
    /// Number of states in the block.
    pub dof: usize,
}

impl Block {
    /// The first block of a state vector, `dof` states.
    pub const fn first(dof: usize) -> Block {
        Block { idx: 0, dof }
    }

    /// The block of `dof` states that follows this one.
    pub const fn then(self, dof: usize) -> Block {
        Block {
            idx: self.end(),
            dof,
        }
    }

    /// One past the block's last index (the state's size after its last block).
    pub const fn end(self) -> usize {
        self.idx + self.dof
    }

    /// Index of the block's `k`-th state (a compile-time error in a `const` when `k` is out of
    /// the block).
    pub const fn at(self, k: usize) -> usize {
        assert!(k < self.dof, "index outside the state block");
        self.idx + k
    }

    /// The block's `k`-th state as a block of its own.
    pub const fn part(self, k: usize) -> Block {
        Block {
            idx: self.at(k),
            dof: 1,
        }
    }

    /// The block's indices.
    pub const fn range(self) -> Range<usize> {
        self.idx..self.end()
    }

    /// True when state `i` belongs to the block.
    pub const fn contains(self, i: usize) -> bool {
        i >= self.idx && i < self.end()
    }
}

/// One named block: what the filter estimates there and in which unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Named {
    /// Name, snake_case (as health and tests print it).
    pub name: &'static str,
    /// The block.
    pub block: Block,
    /// Unit of each state of the block.
    pub unit: &'static str,
}

/// A filter's whole layout: every block in order, and the blocks that the estimator's common
/// code (resets, the calibration states in health) finds in each filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Every block, in state order, covering `0..n` without gaps.
    pub blocks: &'static [Named],
    /// Position of the reference point, ENU (east, north[, up]), m.
    pub position: Block,
    /// The INS's slowly varying position error, ENU, m.
    pub ins_error: Block,
    /// The slowly varying states the filter calibrates while it runs (IMU biases, wheel scale,
    /// steering offset): what health publishes with their σ.
    pub calibration: &'static [Named],
}

impl Layout {
    /// Number of states.
    pub const fn n(&self) -> usize {
        match self.blocks.last() {
            Some(b) => b.block.end(),
            None => 0,
        }
    }

    /// The block named `name`.
    pub fn block(&self, name: &str) -> Option<Block> {
        self.blocks.iter().find(|b| b.name == name).map(|b| b.block)
    }

    /// The blocks follow each other without gaps or overlaps from index 0.
    pub fn is_contiguous(&self) -> bool {
        let mut next = 0;
        for b in self.blocks {
            if b.block.idx != next || b.block.dof == 0 {
                return false;
            }
            next = b.block.end();
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: Block = Block::first(2);
    const B: Block = A.then(1);
    const C: Block = B.then(3);

    #[test]
    fn blocks_follow_each_other() {
        assert_eq!((A.idx, B.idx, C.idx, C.end()), (0, 2, 3, 6));
        assert_eq!(C.at(2), 5);
        assert_eq!(C.range(), 3..6);
        assert!(C.contains(3) && !C.contains(6) && !C.contains(2));
        let layout = Layout {
            blocks: &[
                Named {
                    name: "a",
                    block: A,
                    unit: "m",
                },
                Named {
                    name: "c",
                    block: C,
                    unit: "m",
                },
            ],
            position: A,
            ins_error: C,
            calibration: &[],
        };
        assert!(!layout.is_contiguous(), "b is missing");
        assert_eq!(layout.block("c"), Some(C));
    }

    #[test]
    #[should_panic(expected = "outside the state block")]
    fn an_index_outside_its_block_is_refused() {
        let k = std::hint::black_box(2);
        A.at(k);
    }
}
