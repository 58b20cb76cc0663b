//! Exactness of the fast engines against the reference: with early termination off every
//! engine and option combination must give the reference image (at most 1/255 per 8-bit
//! channel, every pixel) at seeded random views, perspective and orthographic, including
//! close-ups that break Proposition 1. The audit verifies, on the same views, that the
//! conservative approximation never misses an occupied leaf and refining never skips an
//! opaque sample; it also counts how often the paper's literal corner scheme misses.
//!
//! `VOLCAST_SWEEP_VIEWS=N` raises the number of views (default 50); `VOLCAST_SWEEP_SIZE`
//! the image side (default 64).

mod engine_support;

use engine_support::*;
use volcast::engine::audit::{audit, Audit};
use volcast::options::{Approximation, Emptiness, Prop1Policy};
use volcast::{EngineKind, RenderOptions, Renderer};

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn sweep(paper: bool) {
    let views = env_usize("VOLCAST_SWEEP_VIEWS", 50);
    let size = env_usize("VOLCAST_SWEEP_SIZE", 64) as u32;
    let combos = combos();
    let mut renderer = Renderer::new();
    let mut worst = 0u8;
    let mut literal = Audit::default();
    let mut literal_views_missing = 0;
    let mut literal_p1 = Audit::default();
    let mut literal_p1_views = 0;
    let mut literal_p1_views_missing = 0;
    let mut hash = Audit::default();
    let mut fallbacks = 0;
    let mut checked = 0;
    for d in datasets(paper) {
        let phantom = d.name.starts_with("shepp") || d.name.starts_with("marschner");
        if paper == phantom {
            continue;
        }
        let mut rng = Rng(0x5eed ^ d.volume.voxel_count() as u64);
        let raw_t = raw_threshold(&d.tf, &d.volume);
        for i in 0..views {
            let orbit = view(&mut rng, i);
            let (w, h) = if i % 7 == 6 {
                (size, size * 3 / 4 + 1)
            } else {
                (size, size)
            };
            let cam = camera(&d, &orbit, w, h);
            let scene = scene(&d, i);
            let reference = RenderOptions {
                engine: EngineKind::Reference,
                threads: Some(2),
                ..RenderOptions::default()
            };
            let (want, _) = renderer.render(&scene, &cam, &reference).unwrap();
            // Two combos per view, so every combo runs on several datasets and kinds of view.
            for j in [2 * i, 2 * i + 1] {
                let mut o = combos[j % combos.len()].clone();
                if let Emptiness::RawBelow(_) = o.emptiness {
                    o.emptiness = Emptiness::RawBelow(raw_t);
                }
                let (got, stats) = renderer.render(&scene, &cam, &o).unwrap();
                let dd = diff(&got, &want);
                worst = worst.max(dd);
                fallbacks += stats.proposition1_fallbacks;
                checked += 1;
                assert!(
                    dd <= 1,
                    "{} view {i} ({orbit:?}, {w}x{h}, mode {:?}): combo {} differs by {dd}/255\n{o:?}\n{stats:?}",
                    d.name,
                    scene.mode,
                    j % combos.len()
                );
            }
            // The audit of the conservative scheme (with refining) on this view.
            let a_opts = RenderOptions {
                k: [2, 4, 8, 16][i % 4],
                prop1: if i % 2 == 0 {
                    Prop1Policy::Always
                } else {
                    Prop1Policy::Auto
                },
                ..combos[0].clone()
            };
            let occ = renderer.occupancy(&scene, &a_opts).unwrap();
            let a = audit(&scene, &cam, &a_opts, &occ).unwrap();
            assert_eq!(a.opaque_in_empty_leaf, 0, "{} view {i}: {a:?}", d.name);
            assert_eq!(a.occupied_missed, 0, "{} view {i}: {a:?}", d.name);
            assert_eq!(a.opaque_missed, 0, "{} view {i}: {a:?}", d.name);
            assert_eq!(a.opaque_skipped_by_hash, 0, "{} view {i}: {a:?}", d.name);
            hash.add(&a);
            if std::env::var_os("VOLCAST_SWEEP_LITERAL").is_none() {
                continue;
            }
            // The paper's literal scheme at the same k, Prop. 1 not enforced: count misses.
            let l_opts = RenderOptions {
                approximation: Approximation::Corners,
                prop1: Prop1Policy::Never,
                ..a_opts
            };
            let l = audit(&scene, &cam, &l_opts, &occ).unwrap();
            literal_views_missing += (l.opaque_missed > 0) as u32;
            literal.add(&l);
            // ...and with Proposition 1 enforced, as the paper intends.
            let p_opts = RenderOptions {
                prop1: Prop1Policy::Always,
                ..l_opts
            };
            let p = audit(&scene, &cam, &p_opts, &occ).unwrap();
            if p.k_used > 1 {
                literal_p1_views += 1;
                literal_p1_views_missing += (p.opaque_missed > 0) as u32;
                literal_p1.add(&p);
            }
        }
    }
    eprintln!(
        "sweep (paper = {paper}): {checked} fast frames, worst difference {worst}/255, \
         {fallbacks} Prop-1 fallbacks"
    );
    if std::env::var_os("VOLCAST_SWEEP_LITERAL").is_some() {
        eprintln!(
            "  literal corner scheme, Prop. 1 not enforced: {} of {} opaque samples missed \
             ({} of {} rays, {literal_views_missing} views)",
            literal.opaque_missed, literal.opaque_samples, literal.rays_with_misses, literal.rays
        );
        eprintln!(
            "  literal with Prop. 1 enforced (views where k > 1 survived: {literal_p1_views}): \
             {} of {} opaque samples missed ({} rays, {literal_p1_views_missing} views)",
            literal_p1.opaque_missed, literal_p1.opaque_samples, literal_p1.rays_with_misses
        );
    }
    eprintln!(
        "  conservative scheme: {} samples evaluated in empty leaves, {} of them kept by the \
         hash (false positives)",
        hash.samples_in_empty_leaves, hash.hash_false_positives
    );
}

#[test]
fn every_engine_matches_the_reference_on_the_phantoms() {
    sweep(false);
}

#[test]
fn every_engine_matches_the_reference_on_the_paper_datasets() {
    if !data_dir().is_dir() {
        eprintln!("SKIP: {} is absent", data_dir().display());
        return;
    }
    sweep(true);
}
