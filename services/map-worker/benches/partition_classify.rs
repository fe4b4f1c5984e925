//! What a map worker spends per partition: grounding the model (ABox,
//! facts, network) and exact MAP with max-marginals, over every partition
//! of a simulated campus, split exactly as the partitioner splits it.
//!
//! ```text
//! lintel simulate --layout campus --seed 1 --corridors 1352 --segments-out campus.csv
//! LINTEL_CAMPUS_MAP=campus.csv cargo bench -p map-worker --bench partition_classify
//! ```
//!
//! Prints the median over rounds (after one warm-up round) of the summed
//! grounding and solving time, and a checksum of every partition's labels,
//! confidences and indeterminate flags, so two builds can be compared side
//! by side for speed and for byte-identical results.

// The map worker's allocator (services/map-worker).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use std::path::PathBuf;
use std::time::Instant;

use feature_records::codec::{decode, segment_map_records};
use feature_records::partitions::{partition_records, RecordIndex};
use labelling::classify::classify;

/// CPU time this thread has run, from `/proc/thread-self/schedstat` (the
/// machine is shared: wall time would count other processes' turns).
fn thread_cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").expect("reading schedstat");
    let ns: u64 = s
        .split_whitespace()
        .next()
        .and_then(|x| x.parse().ok())
        .expect("schedstat's first field");
    ns as f64 / 1e9
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let Ok(map) = std::env::var("LINTEL_CAMPUS_MAP") else {
        eprintln!(
            "set LINTEL_CAMPUS_MAP to a segment map, e.g. one written by \
             `lintel simulate --layout campus --seed 1 --corridors 1352 --segments-out FILE`"
        );
        std::process::exit(1);
    };
    let model = std::env::var("LINTEL_MODEL")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join("launch/models/hand-set.cralc"));
    let rounds: usize = match std::env::var("LINTEL_ROUNDS") {
        Err(_) => 5,
        Ok(s) => match s.parse() {
            Ok(r) if r >= 1 => r,
            _ => {
                eprintln!("LINTEL_ROUNDS={s}: give a number of measured rounds, at least 1 (one warm-up round comes first)");
                std::process::exit(2);
            }
        },
    };
    // As the map worker does.
    map_worker::keep_freed_memory();
    let onto = cralc::load_ontology(&model).expect("loading the model");
    let file = recordings::segment_map::read_segment_map(std::path::Path::new(&map), 1.0)
        .expect("reading the campus map");
    let geometry: Vec<geometry::Segment> = file.segments.iter().map(|r| r.segment).collect();
    let (_, records) = segment_map_records(&geometry);
    let whole = decode(&records);
    let plan = partition::plan_partitions(
        &whole.features,
        &whole.geometry(),
        &partition::PartitionParams::default(),
    );
    let index = RecordIndex::new(&records);
    let parts: Vec<_> = plan
        .partitions
        .iter()
        .map(|p| decode(&partition_records(&records, &index, &p.core, &p.halo)))
        .collect();
    let segs: usize = parts.iter().map(|d| d.segments.len()).sum();
    let opts = inference::SolveOptions::default();
    if std::env::var("LINTEL_STATS").is_ok() {
        // Shape of the partitions' networks: variables, hidden, induced width.
        let mut widths = std::collections::BTreeMap::<usize, usize>::new();
        let mut wtime = std::collections::BTreeMap::<usize, (f64, f64)>::new();
        let (mut vars, mut hidden, mut entries) = (0usize, 0usize, 0usize);
        for d in &parts {
            let g = labelling::classify::ground_map_for_solving(&onto, &d.geometry(), &d.features)
                .unwrap();
            let t = Instant::now();
            let sol = inference::solve_map(&g.network, &g.evidence, &opts).unwrap();
            let el = t.elapsed().as_secs_f64();
            let mut o2 = opts.clone();
            o2.max_marginals = false;
            let t = Instant::now();
            let _ = inference::solve_map(&g.network, &g.evidence, &o2).unwrap();
            let el2 = t.elapsed().as_secs_f64();
            let e = wtime.entry(sol.stats.induced_width).or_insert((0.0, 0.0));
            e.0 += el;
            e.1 += el2;
            vars += g.network.variables.len();
            hidden += sol.stats.hidden_variables;
            entries = entries.max(sol.stats.max_cluster_entries);
            *widths.entry(sol.stats.induced_width).or_default() += 1;
        }
        for (w, (mm, plain)) in &wtime {
            println!(
                "induced width {w}: {} partitions, solve {:.3} s with max-marginals, {:.3} s without (dominance pruning)",
                widths[w], mm, plain
            );
        }
        println!("variables {vars}, hidden {hidden}, largest cluster {entries} entries, partitions by induced width {widths:?}");
    }
    if std::env::var("LINTEL_GROUND_ONLY").is_ok() {
        // For a profiler: grounding alone, once per partition.
        let c0 = thread_cpu_s();
        for d in &parts {
            std::hint::black_box(
                labelling::classify::ground_map_for_solving(&onto, &d.geometry(), &d.features)
                    .expect("ground"),
            );
        }
        println!(
            "ground only: {:.3} s CPU over {} partitions",
            thread_cpu_s() - c0,
            parts.len()
        );
        return;
    }
    let (mut ground, mut solve, mut total) = (Vec::new(), Vec::new(), Vec::new());
    let (mut ground_cpu, mut total_cpu) = (Vec::new(), Vec::new());
    let mut checksum = 0u64;
    // The labels alone: a change of summation order may move the last bits
    // of the confidences and log-probabilities, never the labels.
    let mut label_sum = 0xcbf2_9ce4_8422_2325u64;
    for round in 0..=rounds {
        let (mut g, mut s) = (0u64, 0u64);
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let mut mix = |x: u64| {
            h ^= x;
            h = h.wrapping_mul(0x0100_0000_01b3);
        };
        let c0 = thread_cpu_s();
        for d in &parts {
            std::hint::black_box(
                labelling::classify::ground_map_for_solving(&onto, &d.geometry(), &d.features)
                    .expect("ground"),
            );
        }
        let c1 = thread_cpu_s();
        let t = Instant::now();
        for d in &parts {
            let c = classify(&onto, &d.geometry(), &d.features, &opts).expect("classify");
            g += c.ground_ns;
            s += c.solve_ns;
            for i in 0..c.labels.len() {
                if round == 0 {
                    label_sum ^= c.labels[i].index() as u64;
                    label_sum = label_sum.wrapping_mul(0x0100_0000_01b3);
                }
                mix(c.labels[i].index() as u64);
                mix(c.confidence[i].to_bits());
                mix(c.indeterminate[i] as u64);
            }
            mix(c.log_prob.to_bits());
            mix(c.method as u64);
        }
        let wall = t.elapsed().as_secs_f64();
        let c2 = thread_cpu_s();
        if round == 0 {
            checksum = h;
            continue; // warm-up
        }
        assert_eq!(h, checksum, "results differ between rounds");
        ground.push(g as f64 / 1e9);
        solve.push(s as f64 / 1e9);
        total.push(wall);
        ground_cpu.push(c1 - c0);
        total_cpu.push(c2 - c1);
    }
    let n = parts.len() as f64;
    let (g, s, t) = (median(ground), median(solve), median(total));
    println!(
        "{map}: {} partitions, {segs} segments (core+halo); median of {rounds} rounds",
        parts.len()
    );
    println!(
        "ground {:.3} s ({:.1} us/partition), solve {:.3} s ({:.1} us/partition), classify total {:.3} s ({:.1} us/partition)",
        g,
        g * 1e6 / n,
        s,
        s * 1e6 / n,
        t,
        t * 1e6 / n
    );
    let (gc, tc) = (median(ground_cpu), median(total_cpu));
    println!(
        "CPU: ground {:.3} s ({:.1} us/partition), classify {:.3} s ({:.1} us/partition), so solve {:.3} s ({:.1} us/partition)",
        gc,
        gc * 1e6 / n,
        tc,
        tc * 1e6 / n,
        tc - gc,
        (tc - gc) * 1e6 / n
    );
    println!("checksum {checksum:016x}, labels only {label_sum:016x}");
}
