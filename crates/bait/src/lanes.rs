//! Fixed-size lane arrays built by plain loops, for the code that runs under `pulp` dispatch.
//!
//! `std::array::from_fn` and `<[T; L]>::map` build their arrays through adaptors (`Drain`, a
//! `try_from_fn` wrapper) that stay out of line inside a SIMD-dispatched function, so each
//! element costs a call there (a profile of the K = 10 000 planner put about 4 % of its time
//! in those adaptors). These two are the same arrays, element by element in index order,
//! built by loops that inline into the caller.

/// `[f(0), f(1), …, f(L − 1)]`, each element computed once, in index order.
#[inline(always)]
pub fn from_fn<T: Copy, const L: usize>(mut f: impl FnMut(usize) -> T) -> [T; L] {
    const { assert!(L > 0, "a lane array has at least one lane") };
    let mut out = [f(0); L];
    for (i, o) in out.iter_mut().enumerate().skip(1) {
        *o = f(i);
    }
    out
}

/// `[f(a[0]), …, f(a[L − 1])]`, in index order.
#[inline(always)]
pub fn map<T: Copy, U: Copy, const L: usize>(a: &[T; L], mut f: impl FnMut(T) -> U) -> [U; L] {
    from_fn(|i| f(a[i]))
}

#[cfg(test)]
mod tests {
    #[test]
    fn lane_arrays_match_the_standard_library_and_run_in_index_order() {
        let mut calls = Vec::new();
        let a: [usize; 5] = super::from_fn(|i| {
            calls.push(i);
            i * i
        });
        assert_eq!(a, std::array::from_fn(|i| i * i));
        assert_eq!(calls, [0, 1, 2, 3, 4]);
        assert_eq!(super::map(&a, |x| x + 1), a.map(|x| x + 1));
        assert_eq!(super::from_fn::<u8, 1>(|_| 7), [7]);
    }
}
