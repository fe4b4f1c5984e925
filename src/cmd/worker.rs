//! `lintel worker`: map workers on this host for a run on another
//! (`lintel run --listen`), over Zenoh. Each worker fetches the run's model
//! (checked against its checksum), announces itself, labels the partitions
//! the run's gateway sends it until the run ends, and says how many it did.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use inference::SolveOptions;
use remote::{keys, LabelFrame, ModelOffer, PartitionFrame};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::Wait;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run's endpoint, as its `--listen` (e.g. `tcp/10.0.0.5:7447`).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: String,
    /// Map workers to run on this host.
    #[arg(long, default_value_t = 1)]
    pub workers: usize,
    /// How long to wait for the run to answer before giving up (seconds).
    #[arg(long, default_value_t = 60.0)]
    pub wait: f64,
    /// Testing aid: sleep this many milliseconds per partition (a slow host).
    #[arg(long, default_value_t = 0, hide = true)]
    pub delay_ms: u64,
    #[command(flatten)]
    pub tls: remote::TlsArgs,
}

/// What one worker did.
#[derive(Debug, Default, Clone, Copy)]
struct Done {
    partitions: u64,
    segments: u64,
    /// Frames refused (not a partition, or not whole).
    refused: u64,
    /// From announcing itself to its first partition.
    first_partition_after: Option<Duration>,
}

pub fn run(a: Args) -> Result<ExitCode> {
    if a.workers == 0 {
        bail!("--workers must be at least 1");
    }
    let connecting = Instant::now();
    let tls = a.tls.files()?;
    let config = remote::session_config(remote::Role::Connect, &a.connect, tls.as_ref())?;
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow!("zenoh: {e}"))
        .with_context(|| format!("connecting to {}", a.connect))?;
    eprintln!(
        "lintel worker: {} worker(s) for the run at {}; {}",
        a.workers,
        a.connect,
        tls.as_ref().map_or_else(
            || "plain TCP: whoever answers at that address is trusted".to_string(),
            remote::TlsFiles::describe
        )
    );
    let deadline = Instant::now() + Duration::from_secs_f64(a.wait.max(0.0));
    let offer = fetch_model(&session, deadline)?;
    let onto = cralc::parse_ontology(&offer.text, &offer.name)
        .map_err(|e| anyhow!("{e}"))
        .with_context(|| format!("the run's model `{}`", offer.name))?;
    eprintln!(
        "lintel worker: model `{}` (checksum {:016x}, {} bytes)",
        offer.name,
        offer.checksum,
        offer.text.len()
    );
    let opts = SolveOptions {
        max_induced_width: offer.max_width,
        ..Default::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    bus::signal::install_stop_handlers();
    eprintln!(
        "lintel worker: connected and given the model in {:.1} ms",
        connecting.elapsed().as_secs_f64() * 1e3
    );
    let results: Vec<Result<Done>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..a.workers)
            .map(|_| {
                let (session, onto, opts, stop) = (&session, &onto, &opts, stop.clone());
                let delay = Duration::from_millis(a.delay_ms);
                s.spawn(move || serve(session, onto, opts, delay, &stop))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow!("a worker thread panicked")))
            })
            .collect()
    });
    let mut total = Done::default();
    let mut failed = false;
    for (k, r) in results.into_iter().enumerate() {
        match r {
            Ok(d) => {
                total.partitions += d.partitions;
                total.segments += d.segments;
                total.refused += d.refused;
                if let Some(t) = d.first_partition_after {
                    eprintln!(
                        "lintel worker: worker {k}: first partition {:.1} ms after it announced itself",
                        t.as_secs_f64() * 1e3
                    );
                }
            }
            Err(e) => {
                failed = true;
                eprintln!("lintel worker: worker {k}: {e:#}");
            }
        }
    }
    println!(
        "lintel worker: classified {} partition(s), {} core segment(s), with {} worker(s)",
        total.partitions, total.segments, a.workers
    );
    // This side closes first (the gateway waits for it): see the gateway's
    // note on zenoh's TLS link.
    let _ = session.close().wait();
    if total.refused > 0 {
        eprintln!(
            "lintel worker: refused {} frame(s) that were not whole partitions",
            total.refused
        );
    }
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// The run's model, asked of its gateway once the gateway is there (its
/// liveliness token, declared after its model queryable), until it answers
/// or `deadline`.
fn fetch_model(session: &zenoh::Session, deadline: Instant) -> Result<ModelOffer> {
    let zerr = |e: zenoh::Error| anyhow!("zenoh: {e}");
    let gateway = session
        .liveliness()
        .declare_subscriber(keys::GATEWAY)
        .history(true)
        .wait()
        .map_err(zerr)?;
    let no_run = || {
        anyhow!("no run answered within the --wait time: is `lintel run --listen` running there, and (with TLS) do the run and this worker trust each other's certificates?")
    };
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match gateway.recv_timeout(left).map_err(zerr)? {
            Some(s) if s.kind() == SampleKind::Put => break,
            Some(_) => continue,
            None => return Err(no_run()),
        }
    }
    loop {
        let replies = session
            .get(keys::MODEL)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(zerr)?;
        if let Ok(reply) = replies.recv() {
            return match reply.result() {
                Ok(sample) => Ok(ModelOffer::from_bytes(&sample.payload().to_bytes())?),
                Err(e) => bail!("the gateway refused the model query: {:?}", e.payload()),
            };
        }
        if Instant::now() >= deadline {
            return Err(no_run());
        }
        // The query went out before the route to the queryable was known.
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The labels frame that answers a partition frame, and its core segments;
/// `None` (said on stderr) for a frame that is not a whole partition.
fn answer(
    onto: &cralc::Ontology,
    opts: &SolveOptions,
    bytes: &[u8],
) -> Result<Option<(Vec<u8>, u64)>> {
    let f = match PartitionFrame::decode(bytes) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("lintel worker: refused a partition: {e}");
            return Ok(None);
        }
    };
    let (header, labels, counts) =
        labelling::classify::label_partition(onto, opts, &f.header, &f.records)?;
    Ok(Some((
        LabelFrame::encode(f.binding, &header, &labels),
        counts.core_segments,
    )))
}

/// One worker: announce, label what comes, until the run says it is over.
fn serve(
    session: &zenoh::Session,
    onto: &cralc::Ontology,
    opts: &SolveOptions,
    delay: Duration,
    stop: &AtomicBool,
) -> Result<Done> {
    let zerr = |e: zenoh::Error| anyhow!("zenoh: {e}");
    let id: u64 = rand::random();
    let partitions = session
        .declare_subscriber(keys::partitions(id))
        .wait()
        .map_err(zerr)?;
    let end = session
        .declare_subscriber(keys::end(id))
        .wait()
        .map_err(zerr)?;
    let gateway = session
        .liveliness()
        .declare_subscriber(keys::GATEWAY)
        .history(true)
        .wait()
        .map_err(zerr)?;
    // Declared after the subscriptions: when the gateway sees it, they exist.
    let _token = session
        .liveliness()
        .declare_token(keys::alive(id))
        .wait()
        .map_err(zerr)?;
    let announced = Instant::now();
    let labels_key = keys::labels(id);
    let mut done = Done::default();
    loop {
        if let Some(s) = partitions
            .recv_timeout(Duration::from_millis(50))
            .map_err(zerr)?
        {
            done.first_partition_after
                .get_or_insert_with(|| announced.elapsed());
            let bytes = s.payload().to_bytes();
            let Some((frame, cores)) = answer(onto, opts, &bytes)? else {
                // Not a partition: said, and left unanswered (the run's
                // deadline gives it to another worker).
                done.refused += 1;
                continue;
            };
            std::thread::sleep(delay);
            session
                .put(&labels_key, frame)
                .congestion_control(CongestionControl::Block)
                .wait()
                .map_err(zerr)?;
            done.partitions += 1;
            done.segments += cores;
            continue;
        }
        if end.try_recv().map_err(zerr)?.is_some() {
            return Ok(done);
        }
        while let Some(g) = gateway.try_recv().map_err(zerr)? {
            if g.kind() == SampleKind::Delete {
                eprintln!("lintel worker: the run's gateway is gone");
                return Ok(done);
            }
        }
        if stop.load(Ordering::Relaxed) || bus::signal::stop_requested() {
            stop.store(true, Ordering::Relaxed);
            return Ok(done);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_or_foreign_frame_is_refused_and_a_whole_one_answered() {
        let onto = cralc::parse_ontology(
            &std::fs::read_to_string(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/launch/models/default.cralc"
            ))
            .unwrap(),
            "default.cralc",
        )
        .unwrap();
        let opts = SolveOptions::default();
        // An empty partition is whole: it is answered with no labels.
        let h = wire::PartitionHeader {
            partition: 5,
            revision: 2,
            ..Default::default()
        };
        let good = PartitionFrame::encode(9, &h, &[]);
        let (frame, cores) = answer(&onto, &opts, &good).unwrap().expect("answered");
        let back = LabelFrame::decode(&frame).unwrap();
        assert_eq!(
            (back.binding, back.header.partition, back.header.revision),
            (9, 5, 2)
        );
        assert_eq!((back.labels.len(), cores), (0, 0));
        assert!(answer(&onto, &opts, &good[..good.len() - 3])
            .unwrap()
            .is_none());
        assert!(answer(&onto, &opts, b"not a frame at all")
            .unwrap()
            .is_none());
        assert!(
            answer(&onto, &opts, &frame).unwrap().is_none(),
            "labels are not a partition"
        );
    }
}
