use std::collections::{BTreeMap, BTreeSet};
use std::rc::Rc;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, SendTimeoutError, Sender, TryRecvError};
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::BackpressureAction;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use std::mem::MaybeUninit;
use wire::{Envelope, EnvelopeKind, Payload, WireHeader};

use crate::ipc::{self as shm, IpcNode};
use crate::local::{Hub, LocalMsg};
use crate::stats::StatsRegistry;
use crate::{ipc_err, signal, BusError, InputSpec, Node, OutputSpec};

/// Hellos of one handshake: spaced out, and far fewer than a subscriber buffers.
const HELLO_INTERVAL: Duration = Duration::from_millis(250);
const MAX_HELLOS: u32 = (shm::SUBSCRIBER_BUFFER / 4) as u32;

/// How long a blocked wait sleeps before it looks at the stop flag again.
const POLL: Duration = Duration::from_millis(100);

pub(crate) enum NodeTransport {
    Ipc(Rc<IpcNode>),
    Local(Arc<Hub>),
}

impl NodeTransport {
    fn wait(&self, instance: &str, timeout: Duration) -> Result<(), BusError> {
        match self {
            NodeTransport::Ipc(n) => n.wait(timeout),
            NodeTransport::Local(h) => {
                h.wait(instance, timeout);
                Ok(())
            }
        }
    }

    fn clone_handle(&self) -> NodeTransport {
        match self {
            NodeTransport::Ipc(n) => NodeTransport::Ipc(n.clone()),
            NodeTransport::Local(h) => NodeTransport::Local(h.clone()),
        }
    }

    fn stop_requested(&self) -> bool {
        match self {
            NodeTransport::Ipc(n) => signal::stop_requested() || n.control_stop_seen(),
            NodeTransport::Local(h) => h.stop_requested(),
        }
    }
}

/// What a node's loop sees.
pub enum Event<P: Payload> {
    /// A batch of data.
    Input(Batch<P>),
    /// Every publisher of this input has finished its stream.
    InputClosed,
    /// A stop was requested (signal or launcher).
    Stop,
}

/// A received batch: read in place from shared memory, or moved through a channel.
pub enum Batch<P: Payload> {
    Ipc(Sample<ipc::Service, [P::Item], P::Header>),
    Local {
        header: P::Header,
        items: Vec<P::Item>,
    },
}

impl<P: Payload> Batch<P> {
    pub fn header(&self) -> &P::Header {
        match self {
            Batch::Ipc(s) => s.user_header(),
            Batch::Local { header, .. } => header,
        }
    }

    pub fn items(&self) -> &[P::Item] {
        match self {
            Batch::Ipc(s) => s.payload(),
            Batch::Local { items, .. } => items,
        }
    }
}

enum InputInner<P: Payload> {
    Ipc {
        sub: Subscriber<ipc::Service, [P::Item], P::Header>,
        ack: Notifier<ipc::Service>,
    },
    Local {
        rx: Receiver<LocalMsg<P>>,
    },
}

/// A typed input port.
pub struct Input<P: Payload> {
    port: String,
    spec: InputSpec,
    inner: InputInner<P>,
    transport: NodeTransport,
    instance: String,
    next_seq: BTreeMap<u32, u64>,
    ended: BTreeSet<u32>,
    closed_reported: bool,
    verify_checksums: bool,
    stats: Arc<StatsRegistry>,
    /// Batches taken in by [`Input::pump`], delivered before anything new.
    pending: std::collections::VecDeque<Batch<P>>,
}

impl<P: Payload> Input<P> {
    pub(crate) fn open(node: &Node, port: &str, spec: &InputSpec) -> Result<Input<P>, BusError> {
        let inner = match &node.transport {
            NodeTransport::Ipc(n) => {
                let f = n
                    .node
                    .service_builder(&shm::service_name(&shm::edge_service(&spec.service))?)
                    .publish_subscribe::<[P::Item]>()
                    .user_header::<P::Header>()
                    .open()
                    .map_err(|e| BusError::Port {
                        port: port.into(),
                        problem: format!("opening '{}': {e:?}", spec.service),
                    })?;
                let sub = f
                    .subscriber_builder()
                    .buffer_size(shm::SUBSCRIBER_BUFFER)
                    .create()
                    .map_err(ipc_err)?;
                // Receive once right away: iceoryx2 connects a subscriber on receive.
                let _ = sub.receive();
                let ackf = n
                    .node
                    .service_builder(&shm::service_name(&shm::ack_service(&spec.service))?)
                    .event()
                    .open()
                    .map_err(ipc_err)?;
                let ack = ackf.notifier_builder().create().map_err(ipc_err)?;
                InputInner::Ipc { sub, ack }
            }
            NodeTransport::Local(hub) => InputInner::Local {
                rx: hub.edge::<P>(&spec.service).1,
            },
        };
        node.stats
            .update_port(true, port, |p| p.services = vec![spec.service.clone()]);
        Ok(Input {
            port: port.to_string(),
            spec: spec.clone(),
            inner,
            transport: node.transport.clone_handle(),
            instance: node.config.instance_id.clone(),
            next_seq: BTreeMap::new(),
            ended: BTreeSet::new(),
            closed_reported: false,
            verify_checksums: true,
            stats: node.stats.clone(),
            pending: std::collections::VecDeque::new(),
        })
    }

    /// Take in everything that has arrived without handing it out yet:
    /// acknowledges publishers' hellos (so a node blocked on its own
    /// handshake never starves its publishers) and queues the data for
    /// [`Input::recv`].
    pub fn pump(&mut self) -> Result<(), BusError> {
        while let Some(ev) = self.receive_one()? {
            match ev {
                Event::Input(b) => {
                    // Own the items: a subscriber may hold only a few samples at once.
                    let owned = Batch::Local {
                        header: *b.header(),
                        items: b.items().to_vec(),
                    };
                    self.pending.push_back(owned);
                }
                _ => break,
            }
        }
        Ok(())
    }

    pub fn port(&self) -> &str {
        &self.port
    }

    /// Skip checksum verification (the latency benchmark measures the hop alone).
    pub fn set_verify_checksums(&mut self, on: bool) {
        self.verify_checksums = on;
    }

    pub fn is_closed(&self) -> bool {
        self.ended.len() as u32 >= self.spec.publishers
    }

    /// Whether publisher `index` (a replica of the producing node) has
    /// ended its stream.
    pub fn has_ended(&self, index: u32) -> bool {
        self.ended.contains(&index)
    }

    /// Block until the next event.
    pub fn recv(&mut self) -> Result<Event<P>, BusError> {
        loop {
            if let Some(ev) = self.try_recv()? {
                return Ok(ev);
            }
            self.transport.wait(&self.instance, POLL)?;
        }
    }

    /// The next event if one is ready (data, end of stream, or stop).
    pub fn try_recv(&mut self) -> Result<Option<Event<P>>, BusError> {
        if let Some(b) = self.pending.pop_front() {
            return Ok(Some(Event::Input(b)));
        }
        self.receive_one()
    }

    fn receive_one(&mut self) -> Result<Option<Event<P>>, BusError> {
        loop {
            if self.is_closed() {
                if !self.closed_reported {
                    self.closed_reported = true;
                }
                return Ok(Some(Event::InputClosed));
            }
            if self.transport.stop_requested() {
                return Ok(Some(Event::Stop));
            }
            let received: Option<Batch<P>> = match &mut self.inner {
                InputInner::Ipc { sub, ack } => match sub.receive().map_err(ipc_err)? {
                    None => None,
                    Some(sample) => {
                        let env = *sample.user_header().envelope();
                        match env.kind() {
                            Some(EnvelopeKind::Hello) => {
                                // A hello starts a publisher's stream (again, after a restart):
                                // its batches count from 0, and an earlier end no longer holds.
                                self.next_seq.insert(env.publisher, 0);
                                self.ended.remove(&env.publisher);
                                let _ = ack.notify_with_custom_event_id(EventId::new(
                                    env.publisher as usize,
                                ));
                                continue;
                            }
                            Some(EnvelopeKind::End) => {
                                self.on_end(env.publisher, env.seq);
                                continue;
                            }
                            Some(EnvelopeKind::Data) => Some(Batch::Ipc(sample)),
                            None => {
                                return Err(BusError::Port {
                                    port: self.port.clone(),
                                    problem: format!("unknown envelope kind {}", env.kind),
                                })
                            }
                        }
                    }
                },
                InputInner::Local { rx } => match rx.try_recv() {
                    Ok(LocalMsg::Data { header, items }) => Some(Batch::Local { header, items }),
                    Ok(LocalMsg::End { publisher, batches }) => {
                        self.on_end(publisher, batches);
                        continue;
                    }
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => {
                        // Every sender is gone without End: a crashed in-process stage.
                        return Err(BusError::Port {
                            port: self.port.clone(),
                            problem: "all publishers disconnected before end of stream".into(),
                        });
                    }
                },
            };
            let Some(batch) = received else {
                return Ok(None);
            };
            self.account(&batch)?;
            return Ok(Some(Event::Input(batch)));
        }
    }

    fn on_end(&mut self, publisher: u32, batches: u64) {
        let expected = self.next_seq.get(&publisher).copied().unwrap_or(0);
        if batches > expected {
            let lost = batches - expected;
            eprintln!("warning: port '{}': publisher {publisher} sent {batches} batches, {lost} never arrived", self.port);
            self.stats
                .update_port(true, &self.port, |p| p.dropped += lost);
        }
        self.ended.insert(publisher);
    }

    fn account(&mut self, batch: &Batch<P>) -> Result<(), BusError> {
        let env = *batch.header().envelope();
        let expected = self.next_seq.entry(env.publisher).or_insert(0);
        let mut lost = 0;
        if env.seq != *expected {
            if env.seq < *expected {
                return Err(BusError::Port {
                    port: self.port.clone(),
                    problem: format!(
                        "publisher {} repeated batch {} (expected {})",
                        env.publisher, env.seq, expected
                    ),
                });
            }
            lost = env.seq - *expected;
            eprintln!(
                "warning: port '{}': {lost} batches of publisher {} lost before batch {}",
                self.port, env.publisher, env.seq
            );
        }
        *expected = env.seq + 1;
        let items = batch.items();
        if self.verify_checksums {
            let sum = wire::checksum(items);
            if sum != env.checksum {
                return Err(BusError::Port {
                    port: self.port.clone(),
                    problem: format!(
                        "batch {} of publisher {} arrived corrupted (checksum mismatch)",
                        env.seq, env.publisher
                    ),
                });
            }
        }
        let n = items.len() as u64;
        self.stats.update_port(true, &self.port, |p| {
            p.batches += 1;
            p.items += n;
            p.checksum = p.checksum.wrapping_add(env.checksum);
            p.dropped += lost;
        });
        Ok(())
    }
}

enum Target<P: Payload> {
    Ipc {
        service: String,
        publisher: Publisher<ipc::Service, [P::Item], P::Header>,
        factory: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
            ipc::Service,
            [P::Item],
            P::Header,
        >,
        ack: Listener<ipc::Service>,
        waker: Option<Notifier<ipc::Service>>,
        connected: bool,
    },
    Local {
        tx: Sender<LocalMsg<P>>,
        wake: Sender<()>,
    },
}

/// A typed output port, with one target per downstream service.
pub struct Output<P: Payload> {
    port: String,
    spec: OutputSpec,
    publisher_index: u32,
    targets: Vec<Target<P>>,
    seq: Vec<u64>,
    closed: bool,
    transport: NodeTransport,
    connect_timeout: Duration,
    stats: Arc<StatsRegistry>,
    node_ipc: Option<Rc<IpcNode>>,
}

impl<P: Payload> Output<P> {
    pub(crate) fn open(node: &Node, port: &str, spec: &OutputSpec) -> Result<Output<P>, BusError> {
        let mut targets = Vec::new();
        let timeout = node.config.backpressure_timeout;
        for (k, service) in spec.services.iter().enumerate() {
            let wake_instance = spec.wake.get(k).cloned().unwrap_or_default();
            match &node.transport {
                NodeTransport::Ipc(n) => {
                    let factory = n
                        .node
                        .service_builder(&shm::service_name(&shm::edge_service(service))?)
                        .publish_subscribe::<[P::Item]>()
                        .user_header::<P::Header>()
                        .open()
                        .map_err(|e| BusError::Port {
                            port: port.into(),
                            problem: format!("opening '{service}': {e:?}"),
                        })?;
                    let publisher = factory
                        .publisher_builder()
                        // Sized for the largest batch up front: a segment that grows
                        // later races with subscribers mapping it (seen as a lost batch).
                        .initial_max_slice_len(P::MAX_BATCH)
                        .allocation_strategy(AllocationStrategy::PowerOfTwo)
                        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                        .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                            if signal::stop_requested() || info.elapsed_time > timeout {
                                BackpressureAction::DiscardDataAndFail
                            } else {
                                if info.retries > 1000 {
                                    // Not a busy spin: a full subscriber is a slow consumer.
                                    std::thread::sleep(Duration::from_micros(50));
                                }
                                BackpressureAction::Retry
                            }
                        })
                        .create()
                        .map_err(ipc_err)?;
                    let ackf = n
                        .node
                        .service_builder(&shm::service_name(&shm::ack_service(service))?)
                        .event()
                        .open()
                        .map_err(ipc_err)?;
                    let ack = ackf.listener_builder().create().map_err(ipc_err)?;
                    let waker = if wake_instance.is_empty() {
                        None
                    } else {
                        Some(n.waker(&wake_instance)?)
                    };
                    targets.push(Target::Ipc {
                        service: service.clone(),
                        publisher,
                        factory,
                        ack,
                        waker,
                        connected: false,
                    });
                }
                NodeTransport::Local(hub) => {
                    let tx = hub.edge::<P>(service).0;
                    let wake = hub.wake_channel(&wake_instance).0;
                    targets.push(Target::Local { tx, wake });
                }
            }
        }
        node.stats
            .update_port(false, port, |p| p.services = spec.services.clone());
        Ok(Output {
            port: port.to_string(),
            spec: spec.clone(),
            publisher_index: node.config.replica,
            seq: vec![0; targets.len()],
            targets,
            closed: false,
            transport: node.transport.clone_handle(),
            connect_timeout: node.config.connect_timeout,
            stats: node.stats.clone(),
            node_ipc: match &node.transport {
                NodeTransport::Ipc(n) => Some(n.clone()),
                _ => None,
            },
        })
    }

    pub fn port(&self) -> &str {
        &self.port
    }

    /// Number of downstream services (replicas this output fans out to).
    pub fn targets(&self) -> usize {
        self.targets.len()
    }

    /// The instance id of target `k`'s consumer, if the run named it.
    pub fn target_instance(&self, k: usize) -> Option<&str> {
        self.spec
            .wake
            .get(k)
            .map(String::as_str)
            .filter(|s| !s.is_empty())
    }

    /// Forget target `k`'s handshake: its consumer was restarted, so the next
    /// send greets the new subscriber first.
    pub fn reconnect(&mut self, k: usize) {
        if let Some(Target::Ipc { connected, .. }) = self.targets.get_mut(k) {
            *connected = false;
            self.seq[k] = 0;
        }
    }

    /// The handshake with target `k` now, calling `pump` while it answers
    /// (as [`Output::send_to_pumping`]); nothing if it is made already.
    pub fn connect_to_pumping(
        &mut self,
        k: usize,
        pump: &mut dyn FnMut() -> Result<(), BusError>,
    ) -> Result<(), BusError> {
        self.connect_pumping(k, pump)
    }

    /// Hello/ack handshake with the target's subscribers, before any data.
    fn connect(&mut self, k: usize) -> Result<(), BusError> {
        self.connect_pumping(k, &mut || Ok(()))
    }

    fn connect_pumping(
        &mut self,
        k: usize,
        pump: &mut dyn FnMut() -> Result<(), BusError>,
    ) -> Result<(), BusError> {
        let publisher_index = self.publisher_index;
        let want = self.spec.subscribers as usize;
        let start = Instant::now();
        let connect_timeout = self.connect_timeout;
        let stop = || self.transport.stop_requested();
        let port = self.port.clone();
        if let Target::Ipc {
            service,
            publisher,
            factory,
            ack,
            waker,
            connected,
            ..
        } = &mut self.targets[k]
        {
            if *connected {
                return Ok(());
            }
            let mut acked = false;
            let mut hellos = 0u32;
            let mut last_hello: Option<Instant> = None;
            while !acked {
                if stop() {
                    return Err(BusError::Stopped);
                }
                if start.elapsed() > connect_timeout {
                    return Err(BusError::HandshakeTimeout {
                        port,
                        what: format!("{want} subscriber(s) of '{service}' to acknowledge"),
                        seconds: connect_timeout.as_secs_f64(),
                    });
                }
                // Greet again now and then (an early hello can be lost before the
                // subscriber's first receive), but never enough to fill its buffer.
                let due = last_hello.is_none_or(|t| t.elapsed() > HELLO_INTERVAL);
                if due
                    && hellos < MAX_HELLOS
                    && factory.dynamic_config().number_of_subscribers() >= want
                {
                    let mut hello = P::Header::default();
                    *hello.envelope_mut() = Envelope {
                        kind: EnvelopeKind::Hello as u32,
                        publisher: publisher_index,
                        seq: 0,
                        checksum: 0,
                    };
                    let s = publisher.loan_slice_uninit(0).map_err(ipc_err)?;
                    let mut s = s.write_from_fn(|_| P::Item::default());
                    *s.user_header_mut() = hello;
                    s.send().map_err(ipc_err)?;
                    hellos += 1;
                    last_hello = Some(Instant::now());
                    if let Some(w) = waker {
                        let _ = w.notify();
                    }
                }
                pump()?;
                // Block on the ack event (not a sleep): the subscriber notifies it.
                let _ = ack.timed_wait(
                    |a| {
                        if a.id.as_value() == publisher_index as usize {
                            acked = true;
                        }
                    },
                    Duration::from_millis(20),
                );
            }
            *connected = true;
        }
        Ok(())
    }

    /// Send one batch to every target (usually exactly one). With no target
    /// (an unconnected output) the batch is only counted.
    pub fn send(&mut self, header: P::Header, items: &[P::Item]) -> Result<(), BusError> {
        if self.targets.is_empty() {
            let sum = wire::checksum(items);
            self.stats.update_port(false, &self.port, |p| {
                p.batches += 1;
                p.items += items.len() as u64;
                p.checksum = p.checksum.wrapping_add(sum);
            });
            return Ok(());
        }
        for k in 0..self.targets.len() {
            self.send_to(k, header, items)?;
        }
        Ok(())
    }

    /// Send one batch to target `k` (one of [`Output::targets`]).
    pub fn send_to(
        &mut self,
        k: usize,
        header: P::Header,
        items: &[P::Item],
    ) -> Result<(), BusError> {
        self.send_impl(k, header, items.len(), Fill::Slice(items))
    }

    /// As [`Output::send_to`], but while waiting for the target's handshake
    /// keep `pump` running (e.g. [`Input::pump`] of an input whose publisher
    /// is itself waiting for this node): two nodes that feed each other
    /// never deadlock on their greetings.
    pub fn send_to_pumping(
        &mut self,
        k: usize,
        header: P::Header,
        items: &[P::Item],
        pump: &mut dyn FnMut() -> Result<(), BusError>,
    ) -> Result<(), BusError> {
        self.connect_pumping(k, pump)?;
        self.send_to(k, header, items)
    }

    /// Send a batch of `len` items written by `fill` directly into the
    /// outgoing buffer (shared memory for iceoryx2: no intermediate copy).
    pub fn send_with(
        &mut self,
        k: usize,
        header: P::Header,
        len: usize,
        fill: impl FnOnce(&mut [P::Item]),
    ) -> Result<(), BusError> {
        self.send_impl(k, header, len, Fill::With(Box::new(fill)))
    }

    /// Start a batch of exactly `len` items written in place, item by item,
    /// with [`BatchWriter::push`]: into a loaned shared-memory sample over
    /// iceoryx2 (zero copy), a `Vec` in process. The checksum is folded in
    /// while the items are written, so [`Output::send_written`] only
    /// publishes: its cost does not grow with the batch.
    pub fn writer(&mut self, k: usize, len: usize) -> Result<BatchWriter<P>, BusError> {
        if self.closed {
            return Err(BusError::Port {
                port: self.port.clone(),
                problem: "send after close".into(),
            });
        }
        if self.targets.is_empty() {
            return Ok(BatchWriter {
                target: k,
                len,
                written: 0,
                sum: wire::Checksum::new(),
                buf: WriterBuf::Counted,
            });
        }
        if k >= self.targets.len() {
            return Err(BusError::Port {
                port: self.port.clone(),
                problem: format!("no target {k} (the output has {})", self.targets.len()),
            });
        }
        self.connect(k)?;
        let buf = match &mut self.targets[k] {
            Target::Ipc { publisher, .. } => {
                WriterBuf::Ipc(publisher.loan_slice_uninit(len).map_err(ipc_err)?)
            }
            Target::Local { .. } => WriterBuf::Local(Vec::with_capacity(len)),
        };
        Ok(BatchWriter {
            target: k,
            len,
            written: 0,
            sum: wire::Checksum::new(),
            buf,
        })
    }

    /// Publish a batch written with [`Output::writer`]; every one of its
    /// items must have been pushed.
    pub fn send_written(
        &mut self,
        batch: BatchWriter<P>,
        mut header: P::Header,
    ) -> Result<(), BusError> {
        if batch.written != batch.len {
            return Err(BusError::Port {
                port: self.port.clone(),
                problem: format!(
                    "batch sent with {} of its {} items written",
                    batch.written, batch.len
                ),
            });
        }
        let k = batch.target;
        let seq = self.seq.get(k).copied().unwrap_or(0);
        let sum = batch.sum.finish();
        *header.envelope_mut() = Envelope {
            kind: EnvelopeKind::Data as u32,
            publisher: self.publisher_index,
            seq,
            checksum: sum,
        };
        let start = Instant::now();
        match batch.buf {
            WriterBuf::Counted => {}
            WriterBuf::Ipc(s) => {
                // SAFETY: `written == len`: every element of the loaned slice
                // was initialised by `push`.
                let mut s = unsafe { s.assume_init() };
                *s.user_header_mut() = header;
                self.publish_ipc(k, s, start)?;
            }
            WriterBuf::Local(items) => {
                self.publish_local(k, LocalMsg::Data { header, items })?;
            }
        }
        self.count_sent(k, batch.len, sum, start);
        Ok(())
    }

    fn publish_ipc(
        &mut self,
        k: usize,
        s: SampleMut<ipc::Service, [P::Item], P::Header>,
        start: Instant,
    ) -> Result<(), BusError> {
        let port = self.port.clone();
        if let Target::Ipc { waker, .. } = &mut self.targets[k] {
            s.send().map_err(|e| {
                if signal::stop_requested() {
                    BusError::Stopped
                } else {
                    BusError::BackpressureTimeout {
                        port: port.clone(),
                        seconds: start.elapsed().as_secs_f64(),
                    }
                    .with_detail(e)
                }
            })?;
            if let Some(w) = waker {
                let _ = w.notify();
            }
        }
        Ok(())
    }

    fn publish_local(&mut self, k: usize, mut msg: LocalMsg<P>) -> Result<(), BusError> {
        let stop = self.transport.clone_handle();
        if let Target::Local { tx, wake } = &mut self.targets[k] {
            loop {
                match tx.send_timeout(msg, POLL) {
                    Ok(()) => break,
                    Err(SendTimeoutError::Timeout(m)) => {
                        if stop.stop_requested() {
                            return Err(BusError::Stopped);
                        }
                        msg = m;
                    }
                    Err(SendTimeoutError::Disconnected(_)) => {
                        return Err(BusError::Port {
                            port: self.port.clone(),
                            problem: "the consumer is gone".into(),
                        })
                    }
                }
            }
            let _ = wake.try_send(());
        }
        Ok(())
    }

    fn count_sent(&mut self, k: usize, len: usize, sum: u64, start: Instant) {
        let blocked = start.elapsed().as_nanos() as u64;
        if let Some(seq) = self.seq.get_mut(k) {
            *seq += 1;
        }
        self.stats.update_port(false, &self.port, |p| {
            p.batches += 1;
            p.items += len as u64;
            p.checksum = p.checksum.wrapping_add(sum);
            p.blocked_ns += blocked;
        });
    }

    fn send_impl(
        &mut self,
        k: usize,
        mut header: P::Header,
        len: usize,
        fill: Fill<'_, P::Item>,
    ) -> Result<(), BusError> {
        if self.closed {
            return Err(BusError::Port {
                port: self.port.clone(),
                problem: "send after close".into(),
            });
        }
        self.connect(k)?;
        let seq = self.seq[k];
        let start = Instant::now();
        let mut envelope = Envelope {
            kind: EnvelopeKind::Data as u32,
            publisher: self.publisher_index,
            seq,
            checksum: 0,
        };
        let sum = match &mut self.targets[k] {
            Target::Ipc { publisher, .. } => {
                let s = publisher.loan_slice_uninit(len).map_err(ipc_err)?;
                // Written once, straight into shared memory.
                let mut s = match fill {
                    Fill::Slice(items) => s.write_from_slice(items),
                    Fill::With(f) => {
                        let mut s = s.write_from_fn(|_| P::Item::default());
                        f(s.payload_mut());
                        s
                    }
                };
                envelope.checksum = wire::checksum(s.payload());
                *header.envelope_mut() = envelope;
                *s.user_header_mut() = header;
                self.publish_ipc(k, s, start)?;
                envelope.checksum
            }
            Target::Local { .. } => {
                let items = match fill {
                    Fill::Slice(items) => items.to_vec(),
                    Fill::With(f) => {
                        let mut items = vec![P::Item::default(); len];
                        f(&mut items);
                        items
                    }
                };
                envelope.checksum = wire::checksum(&items);
                *header.envelope_mut() = envelope;
                self.publish_local(k, LocalMsg::Data { header, items })?;
                envelope.checksum
            }
        };
        self.count_sent(k, len, sum, start);
        Ok(())
    }

    /// End of stream on every target: downstream finishes and exits in order.
    pub fn close(&mut self) -> Result<(), BusError> {
        self.close_pumping(&mut || Ok(()))
    }

    /// [`Output::close`], calling `pump` while a target that was never sent
    /// to is still connecting (as [`Output::send_to_pumping`]): a late
    /// consumer may be waiting for this node to answer it on another port.
    pub fn close_pumping(
        &mut self,
        pump: &mut dyn FnMut() -> Result<(), BusError>,
    ) -> Result<(), BusError> {
        if self.closed {
            return Ok(());
        }
        for k in 0..self.targets.len() {
            self.connect_pumping(k, pump)?;
            self.send_end(k)?;
        }
        self.closed = true;
        let _ = &self.node_ipc;
        Ok(())
    }
}

impl<P: Payload> Output<P> {
    fn send_end(&mut self, k: usize) -> Result<(), BusError> {
        let seq = self.seq[k];
        let env = Envelope {
            kind: EnvelopeKind::End as u32,
            publisher: self.publisher_index,
            seq,
            checksum: 0,
        };
        match &mut self.targets[k] {
            Target::Ipc {
                publisher, waker, ..
            } => {
                let mut h = P::Header::default();
                *h.envelope_mut() = env;
                let s = publisher.loan_slice_uninit(0).map_err(ipc_err)?;
                let mut s = s.write_from_fn(|_| P::Item::default());
                *s.user_header_mut() = h;
                s.send().map_err(ipc_err)?;
                if let Some(w) = waker {
                    let _ = w.notify();
                }
            }
            Target::Local { tx, wake } => {
                let _ = tx.send(LocalMsg::End {
                    publisher: self.publisher_index,
                    batches: seq,
                });
                let _ = wake.try_send(());
            }
        }
        Ok(())
    }

    /// After the stream was closed, end it once more on target `k` alone:
    /// its consumer was restarted after the close (or greeted only then)
    /// and has not seen the end. Greets the new consumer first, calling
    /// `pump` while it answers (as [`Output::send_to_pumping`]).
    pub fn end_again_pumping(
        &mut self,
        k: usize,
        pump: &mut dyn FnMut() -> Result<(), BusError>,
    ) -> Result<(), BusError> {
        if k >= self.targets.len() {
            return Err(BusError::Port {
                port: self.port.clone(),
                problem: format!("no target {k} (the output has {})", self.targets.len()),
            });
        }
        self.reconnect(k);
        self.connect_pumping(k, pump)?;
        self.send_end(k)
    }
}

/// A batch being written in place (see [`Output::writer`]).
pub struct BatchWriter<P: Payload> {
    target: usize,
    len: usize,
    written: usize,
    sum: wire::Checksum,
    buf: WriterBuf<P>,
}

enum WriterBuf<P: Payload> {
    Ipc(SampleMutUninit<ipc::Service, [MaybeUninit<P::Item>], P::Header>),
    Local(Vec<P::Item>),
    /// An unconnected output: items are only counted.
    Counted,
}

impl<P: Payload> BatchWriter<P> {
    /// Write the next item in place. Returns `false` (and writes nothing)
    /// when the batch already holds all the items it was opened for.
    #[inline]
    pub fn push(&mut self, item: P::Item) -> bool {
        if self.written == self.len {
            return false;
        }
        self.sum.update(std::slice::from_ref(&item));
        match &mut self.buf {
            WriterBuf::Ipc(s) => {
                s.payload_mut()[self.written].write(item);
            }
            WriterBuf::Local(v) => v.push(item),
            WriterBuf::Counted => {}
        }
        self.written += 1;
        true
    }

    /// Items written so far.
    pub fn written(&self) -> usize {
        self.written
    }

    /// Items the batch was opened for.
    pub fn capacity(&self) -> usize {
        self.len
    }

    pub fn is_full(&self) -> bool {
        self.written == self.len
    }
}

/// How a batch's items are produced: copied from a slice, or written by a closure.
enum Fill<'a, T> {
    Slice(&'a [T]),
    With(Box<dyn FnOnce(&mut [T]) + 'a>),
}

trait WithDetail {
    fn with_detail(self, e: impl std::fmt::Debug) -> BusError;
}

impl WithDetail for BusError {
    fn with_detail(self, e: impl std::fmt::Debug) -> BusError {
        match self {
            BusError::BackpressureTimeout { port, seconds } => BusError::Port {
                port,
                problem: format!(
                    "no subscriber took data for {seconds:.1} s ({e:?}); is the consumer alive?"
                ),
            },
            other => other,
        }
    }
}

impl Node {
    /// Block until any input of this node may have data, or a stop, or `timeout`.
    pub fn wait(&self, timeout: Duration) -> Result<(), BusError> {
        self.transport.wait(&self.config.instance_id, timeout)
    }
}
