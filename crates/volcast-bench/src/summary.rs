//! The few statistics a benchmark report needs: median, mean, ratios, spread.

/// Median of the finite values (mean of the middle two for an even count); `None` when
/// there is none.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// Mean of the finite values; `None` when there is none.
pub fn mean(values: &[f64]) -> Option<f64> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Smallest finite value.
pub fn min(values: &[f64]) -> Option<f64> {
    values
        .iter()
        .copied()
        .filter(|x| !x.is_nan())
        .reduce(f64::min)
}

/// Median of the pairwise ratios `a[i] / b[i]`: with paired, interleaved measurements
/// this cancels drift that a ratio of medians would keep.
pub fn median_ratio(a: &[f64], b: &[f64]) -> Option<f64> {
    let r: Vec<f64> = a
        .iter()
        .zip(b)
        .filter(|(_, y)| **y > 0.0)
        .map(|(x, y)| x / y)
        .collect();
    median(&r)
}

/// Population standard deviation as a percentage of the mean (0 for an empty list or a
/// non-positive mean), the paper's Figure 10 measure.
pub fn stddev_percent(values: &[f64]) -> f64 {
    volcast::stats::stddev_percent(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_empty_lists() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[f64::NAN, 5.0]), Some(5.0));
    }

    #[test]
    fn mean_and_min() {
        assert_eq!(mean(&[1.0, 2.0, 6.0]), Some(3.0));
        assert_eq!(mean(&[]), None);
        assert_eq!(min(&[3.0, -1.0, 2.0]), Some(-1.0));
    }

    #[test]
    fn paired_ratio_cancels_drift() {
        // The machine slows down 3x over the run; B is always twice A.
        let a = [10.0, 20.0, 30.0];
        let b = [5.0, 10.0, 15.0];
        assert_eq!(median_ratio(&a, &b), Some(2.0));
        // Zero denominators are left out.
        assert_eq!(median_ratio(&[1.0, 4.0], &[0.0, 2.0]), Some(2.0));
        assert_eq!(median_ratio(&[1.0], &[0.0]), None);
    }

    #[test]
    fn spread_in_percent() {
        assert!((stddev_percent(&[1.0, 3.0]) - 50.0).abs() < 1e-12);
        assert_eq!(stddev_percent(&[2.0, 2.0, 2.0]), 0.0);
    }
}
