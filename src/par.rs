//! Data parallelism where the `parallel` feature is on (rayon's iterators), the same code
//! run sequentially, in the same order, where it is off: `par_iter`, `into_par_iter`,
//! `zip` and `with_min_len` then mean their sequential counterparts. Results are
//! reduced in order either way, so they do not depend on the feature or the threads.

#[cfg(feature = "parallel")]
pub(crate) use rayon::prelude::*;

#[cfg(not(feature = "parallel"))]
pub(crate) use seq::{IntoParIter, ParIter};

#[cfg(not(feature = "parallel"))]
mod seq {
    /// A sequential iterator with rayon's tuning methods as no-ops.
    pub(crate) struct Seq<I>(I);

    impl<I: Iterator> Iterator for Seq<I> {
        type Item = I::Item;
        fn next(&mut self) -> Option<I::Item> {
            self.0.next()
        }
        fn size_hint(&self) -> (usize, Option<usize>) {
            self.0.size_hint()
        }
    }

    impl<I: Iterator> Seq<I> {
        /// Rayon's minimum chunk length: nothing to do sequentially.
        pub(crate) fn with_min_len(self, _min: usize) -> Self {
            self
        }
        /// `zip` that keeps the wrapper (so `with_min_len` follows it as with rayon).
        pub(crate) fn zip<J: IntoIterator>(self, other: J) -> Seq<std::iter::Zip<I, J::IntoIter>> {
            Seq(self.0.zip(other))
        }
    }

    /// `par_iter` over a slice (and a `Vec`, by deref).
    pub(crate) trait ParIter<'a> {
        type Iter;
        fn par_iter(&'a self) -> Self::Iter;
    }

    impl<'a, T: 'a> ParIter<'a> for [T] {
        type Iter = Seq<std::slice::Iter<'a, T>>;
        fn par_iter(&'a self) -> Self::Iter {
            Seq(self.iter())
        }
    }

    /// `into_par_iter` over a range of indices.
    pub(crate) trait IntoParIter {
        type Iter;
        fn into_par_iter(self) -> Self::Iter;
    }

    impl IntoParIter for std::ops::Range<usize> {
        type Iter = Seq<std::ops::Range<usize>>;
        fn into_par_iter(self) -> Self::Iter {
            Seq(self)
        }
    }
}
