//! Percentile-bootstrap intervals: deterministic, contain the estimate, shrink with more runs,
//! degenerate for constant data, and ignore non-finite values.

use harness::experiment::report::stats::{bootstrap, difference, quantile, summarize};

#[test]
fn intervals_behave() {
    let v = [0.1, 0.4, 0.35, 0.8, 0.5, 0.2];
    let a = summarize(&v).unwrap();
    assert_eq!(a, summarize(&v).unwrap(), "same values, same interval");
    assert_eq!(a.n, 6);
    assert!((a.mean - v.iter().sum::<f64>() / 6.0).abs() < 1e-12);
    assert!(a.lo < a.mean && a.mean < a.hi);
    assert!(a.lo >= 0.1 && a.hi <= 0.8);

    let many: Vec<f64> = v.iter().cycle().take(60).copied().collect();
    let b = summarize(&many).unwrap();
    assert!(
        (b.hi - b.lo) < 0.6 * (a.hi - a.lo),
        "ten times the runs should narrow the interval: {a:?} {b:?}"
    );

    let c = summarize(&[0.3, 0.3, 0.3]).unwrap();
    assert_eq!((c.lo, c.mean, c.hi), (0.3, 0.3, 0.3));
    let one = summarize(&[0.7]).unwrap();
    assert_eq!((one.n, one.lo, one.hi), (1, 0.7, 0.7));
    assert!(summarize(&[]).is_none());
    assert!(summarize(&[f64::NAN]).is_none());
    assert_eq!(summarize(&[0.2, f64::NAN, 0.4]).unwrap().n, 2);

    let d = difference(&[0.9, 0.8, 0.85, 0.95], &[0.1, 0.2, 0.15, 0.05]).unwrap();
    assert!((d.mean - 0.75).abs() < 1e-12 && d.lo > 0.5 && d.hi < 1.0);
    let e = bootstrap(&[&[1.0, 2.0], &[3.0]], |m| m[0] + m[1], 500, 7).unwrap();
    assert_eq!((e.n, e.mean), (3, 4.5));
    assert!(e.lo >= 4.0 && e.hi <= 5.0);

    assert_eq!(quantile(&[1.0, 2.0, 3.0], 0.5), Some(2.0));
    assert_eq!(quantile(&[1.0, 3.0], 0.25), Some(1.5));
    assert_eq!(quantile(&[], 0.5), None);
}
