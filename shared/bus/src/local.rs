//! The in-process transport: bounded crossbeam channels between threads, with
//! the same stream protocol and counters as the iceoryx2 transport.

use std::any::Any;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crossbeam_channel::{bounded, Receiver, SendTimeoutError, Sender, TryRecvError};
use wire::Payload;

use crate::ipc::SUBSCRIBER_BUFFER;
use crate::transport::{Batch, Filled, Loan, NodeLink, RecvLink, SendLink};
use crate::BusError;

/// How long a blocked send waits before it looks at the stop flag again.
const POLL: Duration = Duration::from_millis(100);

/// One message of an in-process edge: its header (with its envelope) and items.
type LocalMsg<P> = (<P as Payload>::Header, Vec<<P as Payload>::Item>);

/// The channels of one in-process graph, keyed by edge name, and a wake
/// channel per node instance.
#[derive(Default)]
pub struct Hub {
    edges: Mutex<HashMap<String, Box<dyn Any + Send>>>,
    wakes: Mutex<HashMap<String, (Sender<()>, Receiver<()>)>>,
    stop: AtomicBool,
}

impl Hub {
    pub fn new() -> Hub {
        Hub::default()
    }

    fn edge<P: Payload>(&self, name: &str) -> (Sender<LocalMsg<P>>, Receiver<LocalMsg<P>>) {
        let mut edges = self.edges.lock().unwrap();
        let entry = edges
            .entry(name.to_string())
            .or_insert_with(|| Box::new(bounded::<LocalMsg<P>>(SUBSCRIBER_BUFFER)));
        let (tx, rx) = entry
            .downcast_ref::<(Sender<LocalMsg<P>>, Receiver<LocalMsg<P>>)>()
            .unwrap_or_else(|| panic!("edge '{name}' opened with two payload types"));
        (tx.clone(), rx.clone())
    }

    fn wake_channel(&self, instance: &str) -> (Sender<()>, Receiver<()>) {
        let mut wakes = self.wakes.lock().unwrap();
        let (tx, rx) = wakes
            .entry(instance.to_string())
            .or_insert_with(|| bounded(1));
        (tx.clone(), rx.clone())
    }

    /// Ask every node of the graph to stop.
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
        for (tx, _) in self.wakes.lock().unwrap().values() {
            let _ = tx.try_send(());
        }
    }

    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst) || crate::signal::stop_requested()
    }
}

/// One node of an in-process graph.
pub(crate) struct LocalNode {
    hub: Arc<Hub>,
    wake: Receiver<()>,
}

impl LocalNode {
    pub(crate) fn new(hub: Arc<Hub>, instance: &str) -> LocalNode {
        let wake = hub.wake_channel(instance).1;
        LocalNode { hub, wake }
    }

    pub(crate) fn hub(&self) -> &Arc<Hub> {
        &self.hub
    }

    /// The sending end of node `instance`'s wake channel.
    pub(crate) fn waker(&self, instance: &str) -> Sender<()> {
        self.hub.wake_channel(instance).0
    }
}

impl NodeLink for LocalNode {
    fn wait(&self, timeout: Duration) -> Result<(), BusError> {
        let _ = self.wake.recv_timeout(timeout);
        Ok(())
    }

    fn stop_requested(&self) -> bool {
        self.hub.stop_requested()
    }
}

/// The sending end of an in-process edge, and the consumer's wake channel.
pub(crate) struct LocalSender<P: Payload> {
    port: String,
    hub: Arc<Hub>,
    tx: Sender<LocalMsg<P>>,
    wake: Sender<()>,
    /// A live edge: a batch that finds the channel full is not delivered.
    live: bool,
}

impl<P: Payload> LocalSender<P> {
    pub(crate) fn open(
        hub: &Arc<Hub>,
        port: &str,
        service: &str,
        wake: &str,
        live: bool,
    ) -> LocalSender<P> {
        LocalSender {
            port: port.to_string(),
            hub: hub.clone(),
            tx: hub.edge::<P>(service).0,
            wake: hub.wake_channel(wake).0,
            live,
        }
    }
}

impl<P: Payload> SendLink<P> for LocalSender<P> {
    fn subscribers(&self) -> Option<usize> {
        // The channel exists before either end: nothing sent is missed.
        None
    }

    fn wait_ack(&mut self, _publisher: u32, _timeout: Duration) -> bool {
        true
    }

    fn loan(&mut self, len: usize) -> Result<Loan<P>, BusError> {
        Ok(Loan::Owned(Vec::with_capacity(len)))
    }

    fn publish(&mut self, message: Filled<P>) -> Result<(), BusError> {
        let Filled::Owned { header, items } = message else {
            unreachable!("an in-process edge sends only what it lent");
        };
        let mut msg = (header, items);
        if self.live {
            // Full: the consumer misses this frame (its numbers show it).
            if self.tx.try_send(msg).is_ok() {
                let _ = self.wake.try_send(());
            }
            return Ok(());
        }
        loop {
            match self.tx.send_timeout(msg, POLL) {
                Ok(()) => break,
                Err(SendTimeoutError::Timeout(m)) => {
                    if self.hub.stop_requested() {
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
        let _ = self.wake.try_send(());
        Ok(())
    }
}

/// The receiving end of an in-process edge.
pub(crate) struct LocalReceiver<P: Payload> {
    port: String,
    rx: Receiver<LocalMsg<P>>,
}

impl<P: Payload> LocalReceiver<P> {
    pub(crate) fn open(hub: &Hub, port: &str, service: &str) -> LocalReceiver<P> {
        LocalReceiver {
            port: port.to_string(),
            rx: hub.edge::<P>(service).1,
        }
    }
}

impl<P: Payload> RecvLink<P> for LocalReceiver<P> {
    fn receive(&mut self) -> Result<Option<Batch<P>>, BusError> {
        match self.rx.try_recv() {
            Ok((header, items)) => Ok(Some(Batch::Owned { header, items })),
            Err(TryRecvError::Empty) => Ok(None),
            // Every sender is gone without End: a crashed in-process stage.
            Err(TryRecvError::Disconnected) => Err(BusError::Port {
                port: self.port.clone(),
                problem: "all publishers disconnected before end of stream".into(),
            }),
        }
    }

    fn ack(&mut self, _publisher: u32) {}
}
