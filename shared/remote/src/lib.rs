//! Map workers on other hosts, over Zenoh: what a run's gateway and a
//! remote `lintel worker` agree on.
//!
//! The conversation, per remote worker (each picks a random `id` of its own):
//!
//! 1. The worker subscribes to its partitions (`keys::partitions(id)`) and
//!    to its end (`keys::end(id)`), then asks the gateway for the model
//!    (`keys::MODEL`, a query): the model's text and checksum, and the
//!    solver's settings. A model it cannot read, or whose checksum is
//!    wrong, ends it before it takes any work.
//! 2. It declares its liveliness token `keys::alive(id)`. Declarations
//!    travel in order, so when the gateway sees the token the subscriptions
//!    exist: the gateway gives the worker a free slot (a map-worker replica
//!    of the run), and the partitioner then sends it work.
//! 3. Partitions go out as [`PartitionFrame`]s, labels come back as
//!    [`LabelFrame`]s on `keys::labels(id)`, in order.
//! 4. When the token disappears (the worker exits, its host dies, the link
//!    is cut and the lease runs out) the gateway empties the slot, and the
//!    partitioner hands what it held to the workers that remain.
//! 5. At the run's end the gateway puts on `keys::end(id)`.
//!
//! Frames are the wire types' own bytes (`#[repr(C)]`, no padding) behind a
//! short preamble, and a checksum over all of it: a partition costs its
//! in-memory size plus 32 bytes on the wire.

use std::path::{Path, PathBuf};

use bytemuck::{AnyBitPattern, NoUninit};
use serde::{Deserialize, Serialize};
use wire::{FeatureRecord, LabelBatchHeader, PartitionHeader, WireLabel};

/// Where a run listens when `--listen` names no endpoint: loopback only.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

/// Bumped when a frame or key changes meaning.
pub const PROTOCOL: u32 = 1;

/// The key expressions of a run.
pub mod keys {
    /// The gateway's queryable: the model and the solver's settings.
    pub const MODEL: &str = "lintel/model";
    /// The gateway's liveliness token: a worker whose gateway is gone stops.
    pub const GATEWAY: &str = "lintel/gateway";
    /// Every remote worker's liveliness token.
    pub const ALIVE_ANY: &str = "lintel/alive/*";
    /// The labels of every remote worker.
    pub const LABELS_ANY: &str = "lintel/w/*/labels";

    pub fn alive(id: u64) -> String {
        format!("lintel/alive/{id:016x}")
    }
    pub fn partitions(id: u64) -> String {
        format!("lintel/w/{id:016x}/partitions")
    }
    pub fn labels(id: u64) -> String {
        format!("lintel/w/{id:016x}/labels")
    }
    pub fn end(id: u64) -> String {
        format!("lintel/w/{id:016x}/end")
    }

    /// The worker id in `lintel/alive/<id>` or `lintel/w/<id>/...`.
    pub fn id_of(key: &str) -> Option<u64> {
        let rest = key
            .strip_prefix("lintel/alive/")
            .or_else(|| key.strip_prefix("lintel/w/"))?;
        let hex = rest.split('/').next()?;
        if hex.len() != 16 {
            return None;
        }
        u64::from_str_radix(hex, 16).ok()
    }
}

/// Errors of the remote protocol.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    #[error("frame of {len} bytes: {problem}")]
    BadFrame { len: usize, problem: String },
    #[error("endpoint `{endpoint}`: {problem}")]
    BadEndpoint { endpoint: String, problem: String },
    #[error("zenoh configuration: {0}")]
    Config(String),
    #[error("the model sent by the gateway: {0}")]
    BadModel(String),
    #[error("{}: {problem}", file.display())]
    Tls { file: PathBuf, problem: String },
}

/// What the gateway answers on [`keys::MODEL`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelOffer {
    pub protocol: u32,
    /// The model's file name, for messages.
    pub name: String,
    /// The model's text (one file: a model that includes others is refused
    /// by the gateway at start).
    pub text: String,
    /// [`model_checksum`] of `text`.
    pub checksum: u64,
    /// The solver's `--max-width`, as the local workers have it.
    pub max_width: usize,
}

impl ModelOffer {
    pub fn new(name: &str, text: String, max_width: usize) -> ModelOffer {
        ModelOffer {
            protocol: PROTOCOL,
            name: name.to_string(),
            checksum: model_checksum(&text),
            text,
            max_width,
        }
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("a model offer serialises")
    }

    /// The offer, checked: this protocol, and the text its checksum says.
    pub fn from_bytes(bytes: &[u8]) -> Result<ModelOffer, RemoteError> {
        let o: ModelOffer =
            serde_json::from_slice(bytes).map_err(|e| RemoteError::BadModel(e.to_string()))?;
        if o.protocol != PROTOCOL {
            return Err(RemoteError::BadModel(format!(
                "the gateway speaks protocol {}, this worker {PROTOCOL}",
                o.protocol
            )));
        }
        let got = model_checksum(&o.text);
        if got != o.checksum {
            return Err(RemoteError::BadModel(format!(
                "`{}` arrived with checksum {got:016x}, {:016x} was sent",
                o.name, o.checksum
            )));
        }
        Ok(o)
    }
}

pub fn model_checksum(text: &str) -> u64 {
    wire::checksum(text.as_bytes())
}

const PARTITION_MAGIC: [u8; 4] = *b"LTP1";
const LABELS_MAGIC: [u8; 4] = *b"LTL1";
/// Magic, protocol, slot binding, item count.
const PREAMBLE: usize = 4 + 4 + 8 + 8;
const TRAILER: usize = 8;

/// Bytes a frame of `items` items of `I` under header `H` takes.
pub fn frame_len<H, I>(items: usize) -> usize {
    PREAMBLE + std::mem::size_of::<H>() + items * std::mem::size_of::<I>() + TRAILER
}

fn encode<H: NoUninit, I: NoUninit>(magic: [u8; 4], binding: u64, h: &H, items: &[I]) -> Vec<u8> {
    let mut out = Vec::with_capacity(frame_len::<H, I>(items.len()));
    out.extend_from_slice(&magic);
    out.extend_from_slice(&PROTOCOL.to_le_bytes());
    out.extend_from_slice(&binding.to_le_bytes());
    out.extend_from_slice(&(items.len() as u64).to_le_bytes());
    out.extend_from_slice(bytemuck::bytes_of(h));
    out.extend_from_slice(bytemuck::cast_slice(items));
    let sum = wire::checksum(&out[..]);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

fn decode<H: NoUninit + AnyBitPattern, I: NoUninit + AnyBitPattern>(
    magic: [u8; 4],
    bytes: &[u8],
) -> Result<(u64, H, Vec<I>), RemoteError> {
    let bad = |problem: String| RemoteError::BadFrame {
        len: bytes.len(),
        problem,
    };
    let hs = std::mem::size_of::<H>();
    if bytes.len() < PREAMBLE + hs + TRAILER {
        return Err(bad("shorter than a frame's preamble".into()));
    }
    if bytes[..4] != magic {
        return Err(bad(format!(
            "starts with {:?}, not {:?}",
            String::from_utf8_lossy(&bytes[..4]),
            String::from_utf8_lossy(&magic)
        )));
    }
    let u32_at = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
    let u64_at = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap());
    let protocol = u32_at(4);
    if protocol != PROTOCOL {
        return Err(bad(format!(
            "protocol {protocol}, this side speaks {PROTOCOL}"
        )));
    }
    let binding = u64_at(8);
    let count = u64_at(16);
    let body = bytes.len() - PREAMBLE - hs - TRAILER;
    let is = std::mem::size_of::<I>() as u64;
    if count.checked_mul(is) != Some(body as u64) {
        return Err(bad(format!(
            "says {count} items of {is} bytes, carries {body} bytes of items"
        )));
    }
    let end = bytes.len() - TRAILER;
    let sum = u64_at(end);
    if wire::checksum(&bytes[..end]) != sum {
        return Err(bad("checksum mismatch: changed on the way".into()));
    }
    let header: H = bytemuck::pod_read_unaligned(&bytes[PREAMBLE..PREAMBLE + hs]);
    let items: Vec<I> = bytes[PREAMBLE + hs..end]
        .chunks_exact(is as usize)
        .map(bytemuck::pod_read_unaligned)
        .collect();
    Ok((binding, header, items))
}

/// One partition on its way to a remote worker.
#[derive(Debug, Clone, PartialEq)]
pub struct PartitionFrame {
    /// Which slot binding it was sent for (labels carry it back).
    pub binding: u64,
    pub header: PartitionHeader,
    pub records: Vec<FeatureRecord>,
}

impl PartitionFrame {
    pub fn encode(binding: u64, header: &PartitionHeader, records: &[FeatureRecord]) -> Vec<u8> {
        encode(PARTITION_MAGIC, binding, header, records)
    }

    pub fn decode(bytes: &[u8]) -> Result<PartitionFrame, RemoteError> {
        let (binding, header, records) = decode(PARTITION_MAGIC, bytes)?;
        Ok(PartitionFrame {
            binding,
            header,
            records,
        })
    }
}

/// One partition's labels on their way back.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelFrame {
    pub binding: u64,
    pub header: LabelBatchHeader,
    pub labels: Vec<WireLabel>,
}

impl LabelFrame {
    pub fn encode(binding: u64, header: &LabelBatchHeader, labels: &[WireLabel]) -> Vec<u8> {
        encode(LABELS_MAGIC, binding, header, labels)
    }

    pub fn decode(bytes: &[u8]) -> Result<LabelFrame, RemoteError> {
        let (binding, header, labels) = decode(LABELS_MAGIC, bytes)?;
        Ok(LabelFrame {
            binding,
            header,
            labels,
        })
    }
}

/// A Zenoh endpoint as lintel takes it: `tcp/HOST:PORT` (or `tls/`, `quic/`).
pub fn check_endpoint(endpoint: &str) -> Result<(), RemoteError> {
    let bad = |problem: &str| RemoteError::BadEndpoint {
        endpoint: endpoint.to_string(),
        problem: problem.to_string(),
    };
    let (proto, addr) = endpoint
        .split_once('/')
        .ok_or_else(|| bad("expected PROTOCOL/HOST:PORT, e.g. tcp/127.0.0.1:7447"))?;
    if !matches!(proto, "tcp" | "tls" | "quic") {
        return Err(bad("the protocol must be tcp, tls or quic"));
    }
    let (host, port) = addr
        .rsplit_once(':')
        .ok_or_else(|| bad("no port: expected HOST:PORT"))?;
    if host.is_empty() {
        return Err(bad("no host"));
    }
    port.parse::<u16>()
        .map_err(|_| bad("the port is not a number from 0 to 65535"))?;
    Ok(())
}

/// How a session joins the others.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The run's gateway: listens.
    Listen,
    /// A remote worker: connects, and keeps trying until the gateway is up.
    Connect,
}

/// How long a silent link lives: a cut cable is noticed after this.
pub const LEASE_MS: u64 = 3000;

/// Mutual TLS: the certificate authority both sides trust, and this side's
/// own certificate and private key (PEM files). Each side proves it holds a
/// certificate the authority signed; the worker also checks that the run's
/// certificate names the host it connects to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    pub ca: PathBuf,
    pub certificate: PathBuf,
    pub key: PathBuf,
}

impl TlsFiles {
    /// Every file there and readable, and PEM: named when one is not.
    pub fn check(&self) -> Result<(), RemoteError> {
        for (what, path, tag) in [
            ("certificate authority", &self.ca, "CERTIFICATE"),
            ("certificate", &self.certificate, "CERTIFICATE"),
            ("private key", &self.key, "PRIVATE KEY"),
        ] {
            let bad = |problem: String| RemoteError::Tls {
                file: path.clone(),
                problem: format!("{what}: {problem}"),
            };
            let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
            if !text.contains("-----BEGIN") || !text.contains(tag) {
                return Err(bad(format!("not a PEM file with a {tag}")));
            }
        }
        Ok(())
    }

    /// What a side trusts and shows, for its first lines of output.
    pub fn describe(&self) -> String {
        format!(
            "mutual TLS: trusts peers whose certificate {} signed; shows {}",
            self.ca.display(),
            self.certificate.display()
        )
    }
}

/// The TLS flags of `lintel run`, `lintel worker` and the gateway.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct TlsArgs {
    /// Mutual TLS (with a `tls/` endpoint): the certificate authority (PEM)
    /// whose signature a peer must show.
    #[arg(long, value_name = "PEM")]
    pub tls_ca: Option<PathBuf>,
    /// Mutual TLS: this side's certificate (PEM), signed by that authority.
    #[arg(long, value_name = "PEM")]
    pub tls_cert: Option<PathBuf>,
    /// Mutual TLS: this side's private key (PEM).
    #[arg(long, value_name = "PEM")]
    pub tls_key: Option<PathBuf>,
}

impl TlsArgs {
    /// All three files, or none.
    pub fn files(&self) -> Result<Option<TlsFiles>, RemoteError> {
        match (&self.tls_ca, &self.tls_cert, &self.tls_key) {
            (None, None, None) => Ok(None),
            (Some(ca), Some(certificate), Some(key)) => Ok(Some(TlsFiles {
                ca: ca.clone(),
                certificate: certificate.clone(),
                key: key.clone(),
            })),
            _ => Err(RemoteError::Config(
                "mutual TLS needs all of --tls-ca, --tls-cert and --tls-key".into(),
            )),
        }
    }

    /// The flags that give `files` again (for a child process).
    pub fn to_args(files: &TlsFiles) -> Vec<String> {
        vec![
            "--tls-ca".into(),
            files.ca.to_string_lossy().into(),
            "--tls-cert".into(),
            files.certificate.to_string_lossy().into(),
            "--tls-key".into(),
            files.key.to_string_lossy().into(),
        ]
    }
}

/// The Zenoh configuration of one side: a peer with the endpoint, no
/// multicast scouting (a run is found by its address, not on the LAN).
/// A `tls/` endpoint needs `tls`, and `tls` needs a `tls/` endpoint.
pub fn session_config(
    role: Role,
    endpoint: &str,
    tls: Option<&TlsFiles>,
) -> Result<zenoh::Config, RemoteError> {
    check_endpoint(endpoint)?;
    let is_tls = endpoint.starts_with("tls/");
    match (is_tls, tls) {
        (true, None) => {
            return Err(RemoteError::BadEndpoint {
                endpoint: endpoint.into(),
                problem: "a tls/ endpoint needs the TLS files (--tls-ca, --tls-cert, --tls-key)"
                    .into(),
            })
        }
        (false, Some(_)) => {
            return Err(RemoteError::BadEndpoint {
                endpoint: endpoint.into(),
                problem: "TLS files are given: the endpoint must be tls/HOST:PORT".into(),
            })
        }
        _ => {}
    }
    if let Some(t) = tls {
        t.check()?;
    }
    let mut c = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| RemoteError::Config(format!("{key} = {value}: {e}")))
    };
    set("mode", "\"peer\"".into())?;
    set("scouting/multicast/enabled", "false".into())?;
    set("transport/link/tx/lease", LEASE_MS.to_string())?;
    let eps = serde_json::to_string(&[endpoint]).expect("strings serialise");
    if let Some(t) = tls {
        let path =
            |p: &Path| serde_json::to_string(&p.to_string_lossy()).expect("strings serialise");
        set("transport/link/tls/root_ca_certificate", path(&t.ca))?;
        set("transport/link/tls/enable_mtls", "true".into())?;
        match role {
            Role::Listen => {
                set(
                    "transport/link/tls/listen_certificate",
                    path(&t.certificate),
                )?;
                set("transport/link/tls/listen_private_key", path(&t.key))?;
            }
            Role::Connect => {
                set(
                    "transport/link/tls/connect_certificate",
                    path(&t.certificate),
                )?;
                set("transport/link/tls/connect_private_key", path(&t.key))?;
                set("transport/link/tls/verify_name_on_connect", "true".into())?;
            }
        }
    }
    match role {
        Role::Listen => set("listen/endpoints", eps)?,
        Role::Connect => {
            set("connect/endpoints", eps)?;
            // Wait for the gateway however long it takes to come up.
            set("connect/timeout_ms", "-1".into())?;
            set("connect/exit_on_failure", "false".into())?;
        }
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn partition() -> (PartitionHeader, Vec<FeatureRecord>) {
        let h = PartitionHeader {
            partition: 0xfeed,
            revision: 3,
            core_segments: 2,
            halo_segments: 1,
            ..Default::default()
        };
        let recs = (0..5)
            .map(|i| FeatureRecord {
                tag: i,
                a: u64::from(i) * 7,
                geom: [f64::from(i), -1.5, 2.0, 1e-300],
                values: [f64::from(i) / 3.0; 10],
                ..Default::default()
            })
            .collect();
        (h, recs)
    }

    #[test]
    fn a_partition_frame_round_trips_and_costs_its_size_plus_40_bytes() {
        let (h, recs) = partition();
        let bytes = PartitionFrame::encode(42, &h, &recs);
        let in_memory = std::mem::size_of_val(&h) + std::mem::size_of_val(&recs[..]);
        assert_eq!(bytes.len(), in_memory + 32);
        let f = PartitionFrame::decode(&bytes).unwrap();
        assert_eq!((f.binding, f.header, f.records), (42, h, recs));
    }

    #[test]
    fn a_label_frame_round_trips_from_unaligned_bytes() {
        let h = LabelBatchHeader {
            partition: 9,
            log_prob: -3.25,
            ..Default::default()
        };
        let labels = vec![
            WireLabel {
                segment: 5,
                label: 2,
                confidence: 0.75,
                ..Default::default()
            };
            3
        ];
        let mut bytes = vec![0u8];
        bytes.extend(LabelFrame::encode(7, &h, &labels));
        let f = LabelFrame::decode(&bytes[1..]).unwrap();
        assert_eq!((f.binding, f.header, f.labels), (7, h, labels));
    }

    #[test]
    fn a_malformed_frame_is_refused_with_what_is_wrong() {
        let (h, recs) = partition();
        let good = PartitionFrame::encode(1, &h, &recs);
        let err = |b: &[u8]| PartitionFrame::decode(b).unwrap_err().to_string();
        assert!(err(&good[..10]).contains("shorter"));
        assert!(err(&good[..good.len() - 1]).contains("items"));
        let mut flipped = good.clone();
        flipped[100] ^= 1;
        assert!(err(&flipped).contains("checksum"));
        let labels = LabelFrame::encode(1, &LabelBatchHeader::default(), &[]);
        assert!(err(&labels).contains("starts with"));
        let mut lying = good.clone();
        lying[16] += 1; // one item more than it carries
        assert!(err(&lying).contains("says 6 items"));
    }

    #[test]
    fn a_model_offer_is_checked() {
        let o = ModelOffer::new("m.cralc", "concept Door".into(), 18);
        assert_eq!(ModelOffer::from_bytes(&o.to_bytes()).unwrap(), o);
        let mut bad = o.clone();
        bad.text.push('!');
        let e = ModelOffer::from_bytes(&bad.to_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("checksum"), "{e}");
        let mut other = o;
        other.protocol = 99;
        let e = ModelOffer::from_bytes(&other.to_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("protocol 99"), "{e}");
    }

    #[test]
    fn keys_name_the_worker() {
        let id = 0x0123_4567_89ab_cdef;
        assert_eq!(keys::id_of(&keys::alive(id)), Some(id));
        assert_eq!(keys::id_of(&keys::labels(id)), Some(id));
        assert_eq!(keys::id_of("lintel/w/xyz/labels"), None);
    }

    #[test]
    fn endpoints_are_checked_before_zenoh_sees_them() {
        assert!(check_endpoint("tcp/127.0.0.1:7447").is_ok());
        assert!(check_endpoint("tcp/[::1]:7447").is_ok());
        for bad in [
            "127.0.0.1:7447",
            "udp/1.2.3.4:1",
            "tcp/1.2.3.4",
            "tcp/:1",
            "tcp/h:99999",
        ] {
            assert!(check_endpoint(bad).is_err(), "{bad}");
        }
        assert!(session_config(Role::Listen, "tcp/127.0.0.1:0", None).is_ok());
        assert!(session_config(Role::Connect, "tcp/127.0.0.1:7447", None).is_ok());
    }

    #[test]
    fn tls_needs_its_files_and_a_tls_endpoint() {
        let dir = std::env::temp_dir().join(format!("remote-tls-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pem = "-----BEGIN CERTIFICATE-----\nMIIB\n-----END CERTIFICATE-----\n";
        let key = "-----BEGIN PRIVATE KEY-----\nMIIB\n-----END PRIVATE KEY-----\n";
        std::fs::write(dir.join("ca.pem"), pem).unwrap();
        std::fs::write(dir.join("me.pem"), pem).unwrap();
        std::fs::write(dir.join("me.key"), key).unwrap();
        let files = TlsFiles {
            ca: dir.join("ca.pem"),
            certificate: dir.join("me.pem"),
            key: dir.join("me.key"),
        };
        assert!(session_config(Role::Listen, "tls/127.0.0.1:7447", Some(&files)).is_ok());
        let e = session_config(Role::Listen, "tls/127.0.0.1:7447", None).unwrap_err();
        assert!(e.to_string().contains("needs the TLS files"), "{e}");
        let e = session_config(Role::Connect, "tcp/127.0.0.1:7447", Some(&files)).unwrap_err();
        assert!(e.to_string().contains("must be tls/"), "{e}");
        let missing = TlsFiles {
            key: dir.join("nope.key"),
            ..files.clone()
        };
        let e = session_config(Role::Connect, "tls/127.0.0.1:7447", Some(&missing)).unwrap_err();
        assert!(e.to_string().contains("nope.key: private key"), "{e}");
        let swapped = TlsFiles {
            key: dir.join("me.pem"),
            ..files
        };
        let e = swapped.check().unwrap_err();
        assert!(
            e.to_string().contains("not a PEM file with a PRIVATE KEY"),
            "{e}"
        );
    }
}
