//! The stream protocol, written once over any transport
//! ([`crate::transport`]): each publisher greets its subscribers (hello,
//! acknowledged) before data, numbers its batches from 0, checksums them and
//! ends its stream; an input counts what it receives, proves each batch
//! arrived whole, reports what never arrived, and is closed when every
//! publisher has ended.

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::rc::Rc;
use std::sync::Arc;
use std::time::{Duration, Instant};

use wire::{Envelope, EnvelopeKind, Payload, WireHeader};

use crate::ipc::SUBSCRIBER_BUFFER;
use crate::ipc_links::{IpcReceiver, IpcSender};
use crate::local::{LocalReceiver, LocalSender};
use crate::stats::StatsRegistry;
use crate::transport::{Batch, Filled, Loan, NodeInputs, NodeLink, Pump, RecvLink, SendLink};
use crate::{BusError, InputSpec, Node, NodeTransport, OutputSpec};

/// Hellos of one handshake: spaced out, and far fewer than a subscriber buffers.
const HELLO_INTERVAL: Duration = Duration::from_millis(250);
const MAX_HELLOS: u32 = (SUBSCRIBER_BUFFER / 4) as u32;

/// How long a blocked wait sleeps before it looks at the stop flag again.
const POLL: Duration = Duration::from_millis(100);

/// How long one wait for a hello's acknowledgement lasts before the node
/// looks at its own inputs and the stop flag again.
const ACK_WAIT: Duration = Duration::from_millis(20);

/// What a node's loop sees.
pub enum Event<P: Payload> {
    /// A batch of data.
    Input(Batch<P>),
    /// Every publisher of this input has finished its stream.
    InputClosed,
    /// A stop was requested (signal or launcher).
    Stop,
}

/// A typed input port.
pub struct Input<P: Payload> {
    port: String,
    state: Rc<RefCell<InputState<P>>>,
    node: Rc<dyn NodeLink>,
}

struct InputState<P: Payload> {
    port: String,
    spec: InputSpec,
    link: Box<dyn RecvLink<P>>,
    node: Rc<dyn NodeLink>,
    next_seq: BTreeMap<u32, u64>,
    ended: BTreeSet<u32>,
    verify_checksums: bool,
    stats: Arc<StatsRegistry>,
    /// Batches taken in by [`Input::pump`], delivered before anything new.
    pending: VecDeque<Batch<P>>,
}

impl<P: Payload> Input<P> {
    pub(crate) fn open(node: &Node, port: &str, spec: &InputSpec) -> Result<Input<P>, BusError> {
        let link: Box<dyn RecvLink<P>> = match &node.transport {
            NodeTransport::Ipc(n) => Box::new(IpcReceiver::<P>::open(n, port, &spec.service)?),
            NodeTransport::Local(n) => {
                Box::new(LocalReceiver::<P>::open(n.hub(), port, &spec.service))
            }
        };
        node.stats
            .update_port(true, port, |p| p.services = vec![spec.service.clone()]);
        let state = Rc::new(RefCell::new(InputState {
            port: port.to_string(),
            spec: spec.clone(),
            link,
            node: node.link(),
            next_seq: BTreeMap::new(),
            ended: BTreeSet::new(),
            verify_checksums: true,
            stats: node.stats.clone(),
            pending: VecDeque::new(),
        }));
        let pump: Rc<dyn Pump> = state.clone();
        node.inputs.add(Rc::downgrade(&pump));
        Ok(Input {
            port: port.to_string(),
            state,
            node: node.link(),
        })
    }

    /// Take in everything that has arrived without handing it out yet:
    /// acknowledges publishers' hellos and queues the data for
    /// [`Input::recv`]. The node does this for all its inputs while one of
    /// its outputs waits for a handshake; a stage need not.
    pub fn pump(&mut self) -> Result<(), BusError> {
        self.state.borrow_mut().pump()
    }

    pub fn port(&self) -> &str {
        &self.port
    }

    /// Skip checksum verification (the latency benchmark measures the hop alone).
    pub fn set_verify_checksums(&mut self, on: bool) {
        self.state.borrow_mut().verify_checksums = on;
    }

    pub fn is_closed(&self) -> bool {
        self.state.borrow().is_closed()
    }

    /// Whether publisher `index` (a replica of the producing node) has
    /// ended its stream.
    pub fn has_ended(&self, index: u32) -> bool {
        self.state.borrow().ended.contains(&index)
    }

    /// Block until the next event.
    pub fn recv(&mut self) -> Result<Event<P>, BusError> {
        loop {
            if let Some(ev) = self.try_recv()? {
                return Ok(ev);
            }
            self.node.wait(POLL)?;
        }
    }

    /// The next event if one is ready (data, end of stream, or stop).
    pub fn try_recv(&mut self) -> Result<Option<Event<P>>, BusError> {
        let mut state = self.state.borrow_mut();
        if let Some(b) = state.pending.pop_front() {
            return Ok(Some(Event::Input(b)));
        }
        state.receive_one()
    }
}

impl<P: Payload> Pump for RefCell<InputState<P>> {
    fn pump(&self) -> Result<(), BusError> {
        // Borrowed already: the input is in the middle of its own receive.
        match self.try_borrow_mut() {
            Ok(mut state) => state.pump(),
            Err(_) => Ok(()),
        }
    }
}

impl<P: Payload> InputState<P> {
    fn is_closed(&self) -> bool {
        self.ended.len() as u32 >= self.spec.publishers
    }

    fn pump(&mut self) -> Result<(), BusError> {
        while let Some(Event::Input(b)) = self.receive_one()? {
            // Own the items: a subscriber may hold only a few samples at once.
            let owned = Batch::Owned {
                header: *b.header(),
                items: b.items().to_vec(),
            };
            self.pending.push_back(owned);
        }
        Ok(())
    }

    fn receive_one(&mut self) -> Result<Option<Event<P>>, BusError> {
        loop {
            if self.is_closed() {
                return Ok(Some(Event::InputClosed));
            }
            if self.node.stop_requested() {
                return Ok(Some(Event::Stop));
            }
            let Some(batch) = self.link.receive()? else {
                return Ok(None);
            };
            let env = *batch.header().envelope();
            match env.kind() {
                Some(EnvelopeKind::Hello) => {
                    // A hello starts a publisher's stream (again, after a restart):
                    // its batches count from 0, and an earlier end no longer holds.
                    self.next_seq.insert(env.publisher, 0);
                    self.ended.remove(&env.publisher);
                    self.link.ack(env.publisher);
                }
                Some(EnvelopeKind::End) => self.on_end(env.publisher, env.seq),
                Some(EnvelopeKind::Data) => {
                    self.account(&batch)?;
                    return Ok(Some(Event::Input(batch)));
                }
                None => {
                    return Err(BusError::Port {
                        port: self.port.clone(),
                        problem: format!("unknown envelope kind {}", env.kind),
                    })
                }
            }
        }
    }
    fn on_end(&mut self, publisher: u32, batches: u64) {
        let expected = self.next_seq.get(&publisher).copied().unwrap_or(0);
        if batches > expected {
            let lost = batches - expected;
            self.missed(lost, || {
                format!("publisher {publisher} sent {batches} batches, {lost} never arrived")
            });
        }
        self.ended.insert(publisher);
    }

    /// `lost` batches never arrived: lost, with a warning, or on a live
    /// input, which misses frames by design, skipped.
    fn missed(&self, lost: u64, what: impl FnOnce() -> String) {
        if lost == 0 {
            return;
        }
        if self.spec.live {
            self.stats
                .update_port(true, &self.port, |p| p.skipped += lost);
        } else {
            eprintln!("warning: port '{}': {}", self.port, what());
            self.stats
                .update_port(true, &self.port, |p| p.dropped += lost);
        }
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
        self.missed(lost, || {
            format!(
                "{lost} batches of publisher {} lost before batch {}",
                env.publisher, env.seq
            )
        });
        let n = items.len() as u64;
        self.stats.update_port(true, &self.port, |p| {
            p.batches += 1;
            p.items += n;
            p.checksum = p.checksum.wrapping_add(env.checksum);
        });
        Ok(())
    }
}

/// A typed output port, with one target per downstream service.
pub struct Output<P: Payload> {
    port: String,
    spec: OutputSpec,
    publisher_index: u32,
    links: Vec<Box<dyn SendLink<P>>>,
    /// Per target: the handshake is made.
    connected: Vec<bool>,
    seq: Vec<u64>,
    closed: bool,
    node: Rc<dyn NodeLink>,
    inputs: Rc<NodeInputs>,
    connect_timeout: Duration,
    stats: Arc<StatsRegistry>,
}

impl<P: Payload> Output<P> {
    pub(crate) fn open(node: &Node, port: &str, spec: &OutputSpec) -> Result<Output<P>, BusError> {
        let mut links: Vec<Box<dyn SendLink<P>>> = Vec::new();
        for (k, service) in spec.services.iter().enumerate() {
            let wake = spec.wake.get(k).map(String::as_str).unwrap_or_default();
            links.push(match &node.transport {
                NodeTransport::Ipc(n) => Box::new(IpcSender::<P>::open(
                    n,
                    port,
                    service,
                    wake,
                    node.config.backpressure_timeout,
                    spec.live,
                )?),
                NodeTransport::Local(n) => Box::new(LocalSender::<P>::open(
                    n.hub(),
                    port,
                    service,
                    wake,
                    spec.live,
                )),
            });
        }
        node.stats
            .update_port(false, port, |p| p.services = spec.services.clone());
        Ok(Output {
            port: port.to_string(),
            spec: spec.clone(),
            publisher_index: node.config.replica,
            connected: vec![false; links.len()],
            seq: vec![0; links.len()],
            links,
            closed: false,
            node: node.link(),
            inputs: node.inputs.clone(),
            connect_timeout: node.config.connect_timeout,
            stats: node.stats.clone(),
        })
    }

    pub fn port(&self) -> &str {
        &self.port
    }

    /// Number of downstream services (replicas this output fans out to).
    pub fn targets(&self) -> usize {
        self.links.len()
    }

    /// How many subscribers target `k`'s service has now, where the
    /// transport can tell (iceoryx2; `None` in process, where the channel
    /// exists before either end). A live output's producer reads it to see
    /// a viewer arrive.
    pub fn subscribers(&self, k: usize) -> Option<usize> {
        self.links.get(k).and_then(|l| l.subscribers())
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
        if self.links.get(k).is_some_and(|l| l.subscribers().is_some()) {
            self.connected[k] = false;
            self.seq[k] = 0;
        }
    }

    fn check_target(&self, k: usize) -> Result<(), BusError> {
        if k >= self.links.len() {
            return Err(BusError::Port {
                port: self.port.clone(),
                problem: format!("no target {k} (the output has {})", self.links.len()),
            });
        }
        Ok(())
    }

    /// The hello/ack handshake with target `k`'s subscribers now (nothing if
    /// it is made already). Every send makes it first if needed; this makes
    /// it at a moment the stage knows the consumer is listening.
    ///
    /// While it waits, the node takes in what arrives on all its inputs and
    /// acknowledges their hellos, so two nodes that feed each other never
    /// deadlock on their greetings.
    pub fn connect_to(&mut self, k: usize) -> Result<(), BusError> {
        self.check_target(k)?;
        // A live output greets nobody: whoever listens gets what comes.
        if self.connected[k] || self.spec.live {
            return Ok(());
        }
        let want = self.spec.subscribers as usize;
        let start = Instant::now();
        let mut hellos = 0u32;
        let mut last_hello: Option<Instant> = None;
        loop {
            let Some(attached) = self.links[k].subscribers() else {
                break;
            };
            if self.node.stop_requested() {
                return Err(BusError::Stopped);
            }
            if start.elapsed() > self.connect_timeout {
                return Err(BusError::HandshakeTimeout {
                    port: self.port.clone(),
                    what: format!(
                        "{want} subscriber(s) of '{}' to acknowledge",
                        self.spec.services[k]
                    ),
                    seconds: self.connect_timeout.as_secs_f64(),
                });
            }
            // Greet again now and then (an early hello can be lost before the
            // subscriber's first receive), but never enough to fill its buffer.
            let due = last_hello.is_none_or(|t| t.elapsed() > HELLO_INTERVAL);
            if due && hellos < MAX_HELLOS && attached >= want {
                self.send_control(k, EnvelopeKind::Hello, 0)?;
                hellos += 1;
                last_hello = Some(Instant::now());
            }
            self.inputs.pump_all()?;
            if self.links[k].wait_ack(self.publisher_index, ACK_WAIT) {
                break;
            }
        }
        self.connected[k] = true;
        Ok(())
    }

    /// A message of no items whose envelope is all it says (hello, end).
    fn send_control(&mut self, k: usize, kind: EnvelopeKind, seq: u64) -> Result<(), BusError> {
        let mut header = P::Header::default();
        *header.envelope_mut() = Envelope {
            kind: kind as u32,
            publisher: self.publisher_index,
            seq,
            checksum: 0,
        };
        let mut message = self.links[k].loan(0)?.copy_from(&[]);
        message.set_header(header);
        self.links[k].publish(message)
    }

    /// Send one batch to every target (usually exactly one). With no target
    /// (an unconnected output) the batch is only counted.
    pub fn send(&mut self, header: P::Header, items: &[P::Item]) -> Result<(), BusError> {
        if self.links.is_empty() {
            let sum = wire::checksum(items);
            self.stats.update_port(false, &self.port, |p| {
                p.batches += 1;
                p.items += items.len() as u64;
                p.checksum = p.checksum.wrapping_add(sum);
            });
            return Ok(());
        }
        for k in 0..self.links.len() {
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
        let loan = self.open_batch(k, items.len())?;
        self.publish(k, header, loan.copy_from(items))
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
        let loan = self.open_batch(k, len)?;
        self.publish(k, header, loan.fill_with(len, fill))
    }

    /// A buffer for a batch of `len` items to target `k`, the handshake made.
    fn open_batch(&mut self, k: usize, len: usize) -> Result<Loan<P>, BusError> {
        if self.closed {
            return Err(BusError::Port {
                port: self.port.clone(),
                problem: "send after close".into(),
            });
        }
        self.connect_to(k)?;
        self.links[k].loan(len)
    }

    /// Number, checksum and send a written batch to target `k`.
    fn publish(&mut self, k: usize, header: P::Header, message: Filled<P>) -> Result<(), BusError> {
        let sum = wire::checksum(message.items());
        self.publish_summed(k, header, message, sum)
    }

    fn publish_summed(
        &mut self,
        k: usize,
        mut header: P::Header,
        mut message: Filled<P>,
        sum: u64,
    ) -> Result<(), BusError> {
        let len = message.items().len();
        *header.envelope_mut() = Envelope {
            kind: EnvelopeKind::Data as u32,
            publisher: self.publisher_index,
            seq: self.seq[k],
            checksum: sum,
        };
        message.set_header(header);
        let start = Instant::now();
        self.links[k].publish(message)?;
        let blocked = start.elapsed().as_nanos() as u64;
        self.seq[k] += 1;
        self.stats.update_port(false, &self.port, |p| {
            p.batches += 1;
            p.items += len as u64;
            p.checksum = p.checksum.wrapping_add(sum);
            p.blocked_ns += blocked;
        });
        Ok(())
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
        let buf = if self.links.is_empty() {
            None
        } else {
            Some(self.open_batch(k, len)?)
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
        header: P::Header,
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
        let sum = batch.sum.finish();
        let message = match batch.buf {
            None => {
                // An unconnected output: counted as sent.
                self.stats.update_port(false, &self.port, |p| {
                    p.batches += 1;
                    p.items += batch.len as u64;
                    p.checksum = p.checksum.wrapping_add(sum);
                });
                return Ok(());
            }
            // SAFETY: `written == len`: every element of the loaned slice
            // was initialised by `push`.
            Some(Loan::Shared(s)) => Filled::Shared(unsafe { s.assume_init() }),
            Some(Loan::Owned(items)) => Filled::Owned {
                header: P::Header::default(),
                items,
            },
        };
        self.publish_summed(batch.target, header, message, sum)
    }

    /// End of stream on every target: downstream finishes and exits in
    /// order. A target never sent to is greeted first.
    pub fn close(&mut self) -> Result<(), BusError> {
        if self.closed {
            return Ok(());
        }
        for k in 0..self.links.len() {
            self.connect_to(k)?;
            self.send_control(k, EnvelopeKind::End, self.seq[k])?;
        }
        self.closed = true;
        Ok(())
    }

    /// After the stream was closed, end it once more on target `k` alone:
    /// its consumer was restarted after the close (or greeted only then)
    /// and has not seen the end. Greets the new consumer first.
    pub fn end_again(&mut self, k: usize) -> Result<(), BusError> {
        self.check_target(k)?;
        self.reconnect(k);
        self.connect_to(k)?;
        self.send_control(k, EnvelopeKind::End, self.seq[k])
    }
}

/// A batch being written in place (see [`Output::writer`]).
pub struct BatchWriter<P: Payload> {
    target: usize,
    len: usize,
    written: usize,
    sum: wire::Checksum,
    /// `None` for an unconnected output: items are only counted.
    buf: Option<Loan<P>>,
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
            Some(Loan::Shared(s)) => {
                s.payload_mut()[self.written].write(item);
            }
            Some(Loan::Owned(v)) => v.push(item),
            None => {}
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

impl Node {
    /// Block until any input of this node may have data, or a stop, or `timeout`.
    pub fn wait(&self, timeout: Duration) -> Result<(), BusError> {
        self.link().wait(timeout)
    }
}
