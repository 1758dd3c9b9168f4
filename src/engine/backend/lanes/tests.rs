//! The lane kernel against the scalar reference, bit for bit.

use super::*;
use crate::physics::integrate::integrate;
use crate::physics::plan::initial_state;

/// Each lane is the scalar reference bit for bit, including a partly filled call, a
/// diverging lane among healthy ones and a unidirectional ring.
#[test]
fn lanes_equal_the_scalar_reference_exactly() {
    let plan = Plan { transient_periods: 30, measure_periods: 6, ..Plan::default() };
    for (coupling, lambdas) in [
        (Coupling::Bidirectional, vec![-0.9, -0.884, -0.883, 0.5, -0.7, -0.1, 0.2, -0.3]),
        (Coupling::Unidirectional, vec![0.01, -0.5, 0.3]),
    ] {
        let mut models: Vec<Physical> = lambdas
            .iter()
            .map(|&lambda| Physical { n: 4, lambda, coupling, ..Physical::default() })
            .collect();
        models[1].a_d = 3e-2;
        models[1].cubic = -2000.0;
        models[2].masses = Some(vec![0.9e-9, 1e-9, 1.1e-9, 1e-9]);
        let states: Vec<Vec<f64>> = models.iter().map(|m| initial_state(m, &plan, None)).collect();
        let lanes = integrate_lanes(&models, &plan, &states);
        for (i, m) in models.iter().enumerate() {
            let scalar = integrate::<f64>(m, &plan, &states[i]);
            if scalar.status == observables::Status::Diverged {
                assert_eq!(lanes[i].status, scalar.status);
            } else {
                assert_eq!(lanes[i], scalar, "{coupling:?} lane {i}");
            }
        }
        if coupling == Coupling::Bidirectional {
            assert_eq!(lanes[1].status, observables::Status::Diverged);
        }
    }
}

/// Noisy lanes are the scalar reference bit for bit (the noise drawn lane by lane from
/// each ring's own stream): both kernel shapes (N = 3 loops, N = 8 written out), mass
/// mismatch (per-gyroscope noise gains), a partly filled call, and a call mixing noisy and
/// noiseless rings (which runs on the scalar reference).
#[test]
fn noisy_lanes_equal_the_scalar_reference_exactly() {
    let plan = Plan { transient_periods: 7, measure_periods: 5, ..Plan::default() };
    for (n, count) in [(3, 8), (8, 5)] {
        let mut models: Vec<Physical> = (0..count)
            .map(|i| Physical {
                n,
                lambda: -0.9 + 0.1 * i as f64,
                noise_d: 1e-13 * (1 + i) as f64,
                point: 40 + i as u64,
                ..Physical::default()
            })
            .collect();
        models[1].masses = Some((0..n).map(|j| 1e-9 * (1.0 + 0.05 * j as f64)).collect());
        models[2].tau_c = 3e-5;
        let states: Vec<Vec<f64>> = models.iter().map(|m| initial_state(m, &plan, None)).collect();
        assert!(in_lanes(&models));
        let lanes = integrate_lanes(&models, &plan, &states);
        for (i, m) in models.iter().enumerate() {
            assert_eq!(lanes[i], integrate::<f64>(m, &plan, &states[i]), "N = {n}, ring {i}");
        }
        models[0].noise_d = 0.0;
        assert!(!in_lanes(&models));
        let mixed = integrate_lanes(&models, &plan, &states);
        assert_eq!(mixed[0], integrate::<f64>(&models[0], &plan, &states[0]));
        assert_eq!(mixed[1..], lanes[1..]);
    }
}

/// Every kernel shape, whatever this CPU's build would choose ([`Shape`]): the builds for
/// AVX2 and for AVX-512 (`WIDE`) of N = 2 (fused against split stages, loops written out), 3
/// (fused against split, loops), 4 (the same, loops written out), 6 and 8 (split, loops against
/// written out), 12 (loops, on AVX2 reading the first gyroscope's coefficients for uniform
/// rings, against written out), called through the baseline target so that they are checked
/// on any machine; both couplings (in the written-out kernels each one's own compiled
/// stencil), noiseless and noisy (each target's shape of the noise draws), uniform rings and
/// rings with mass mismatch in one of them; each the scalar reference bit for bit.
#[test]
fn every_kernel_shape_equals_the_scalar_reference_exactly() {
    let plan = Plan { transient_periods: 6, measure_periods: 4, ..Plan::default() };
    fn shapes<const N: usize>(models: &[Physical], plan: &Plan, states: &[Vec<f64>]) {
        let shape = |wide| match wide {
            false => (Shape::<N, false>::WRITTEN, Shape::<N, false>::FUSED),
            true => (Shape::<N, true>::WRITTEN, Shape::<N, true>::FUSED),
        };
        let lanes: Vec<Physical> =
            (0..LANES).map(|l| models[l.min(models.len() - 1)].clone()).collect();
        let uniform = LaneParams::<N>::new(&lanes, plan).uniform;
        assert_eq!(uniform, models.iter().all(|m| m.masses.is_none()), "N = {N}");
        assert_ne!(shape(false), shape(true), "N = {N}: one shape for both targets");
        let noisy = models[0].noise_d != 0.0;
        let [narrow, wide] = if noisy {
            [
                integrate_generic::<N, true, false>(models, plan, states),
                integrate_generic::<N, true, true>(models, plan, states),
            ]
        } else {
            [
                integrate_generic::<N, false, false>(models, plan, states),
                integrate_generic::<N, false, true>(models, plan, states),
            ]
        };
        for (i, m) in models.iter().enumerate() {
            let scalar = integrate::<f64>(m, plan, &states[i]);
            for (wide, rows) in [(false, &narrow), (true, &wide)] {
                let (written, fused) = shape(wide);
                let coupling = m.coupling;
                assert_eq!(
                    rows[i], scalar,
                    "N = {N}, written out {written}, fused {fused}, {coupling:?}, noisy {noisy}, \
                     uniform {uniform}, ring {i}"
                );
            }
        }
    }
    let couplings = [Coupling::Bidirectional, Coupling::Unidirectional];
    for ((n, noise_d, coupling), mismatch) in [2, 3, 4, 6, 8, 12]
        .into_iter()
        .flat_map(|n| [0.0, 1e-13].into_iter().flat_map(move |d| couplings.map(|c| (n, d, c))))
        .flat_map(|case| [(case, true), (case, false)])
    {
        let models: Vec<Physical> = [-0.9, -0.6, 0.2]
            .iter()
            .enumerate()
            .map(|(i, &lambda)| Physical {
                n,
                lambda,
                noise_d,
                coupling,
                point: i as u64,
                masses: (mismatch && i == 1)
                    .then(|| (0..n).map(|j| 1e-9 + 1e-11 * j as f64).collect()),
                ..Physical::default()
            })
            .collect();
        let states: Vec<Vec<f64>> = models.iter().map(|m| initial_state(m, &plan, None)).collect();
        match n {
            2 => shapes::<2>(&models, &plan, &states),
            3 => shapes::<3>(&models, &plan, &states),
            4 => shapes::<4>(&models, &plan, &states),
            6 => shapes::<6>(&models, &plan, &states),
            8 => shapes::<8>(&models, &plan, &states),
            _ => shapes::<12>(&models, &plan, &states),
        }
    }
}

/// The smallest and largest compiled kernels, sizes between, in whichever shape this CPU's
/// build gives them ([`Shape`]; `every_kernel_shape_equals_the_scalar_reference_exactly`
/// checks every shape on any CPU), and a size that falls back to the scalar path.
#[test]
fn every_ring_size_matches_the_scalar_reference() {
    let plan = Plan { transient_periods: 5, measure_periods: 2, ..Plan::default() };
    for n in [2, 3, 5, 8, 16, 17] {
        assert_eq!(has_kernel(n), n <= 16);
        let models: Vec<Physical> = [-0.5, -0.7, 0.3]
            .iter()
            .map(|&lambda| Physical { n, lambda, ..Physical::default() })
            .collect();
        let states: Vec<Vec<f64>> = models.iter().map(|m| initial_state(m, &plan, None)).collect();
        let lanes = integrate_lanes(&models, &plan, &states);
        for (i, m) in models.iter().enumerate() {
            assert_eq!(lanes[i], integrate::<f64>(m, &plan, &states[i]), "N = {n}, ring {i}");
        }
    }
}

/// [`LaneParams::uniform`]: rings without mass mismatch, and with equal masses given, are
/// uniform; one lane with mismatch makes the call not uniform, and putting a uniform ring into
/// that lane ([`LaneParams::set`], as the adaptive transient does) makes it uniform again.
#[test]
fn uniformity_follows_the_lanes_coefficients() {
    let plan = Plan::default();
    let ring = |masses: Option<Vec<f64>>| Physical { n: 12, masses, ..Physical::default() };
    let mut models = vec![ring(None); LANES];
    models[3] = ring(Some(vec![1e-9; 12]));
    let mut p = LaneParams::<12>::new(&models, &plan);
    assert!(p.uniform);
    let mut masses = vec![1e-9; 12];
    masses[11] = 1.01e-9;
    p.set(5, &ring(Some(masses.clone())), &plan);
    assert!(!p.uniform);
    p.set(5, &ring(None), &plan);
    assert!(p.uniform);
    models[7] = ring(Some(masses));
    assert!(!LaneParams::<12>::new(&models, &plan).uniform);
}
