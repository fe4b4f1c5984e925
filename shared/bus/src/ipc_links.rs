//! The iceoryx2 transport's edges: a publish-subscribe slice service per
//! edge, an event service on which subscribers acknowledge hellos, and the
//! consumer's wake service (see [`crate::ipc`] for the layout).

use std::rc::Rc;
use std::time::{Duration, Instant};

use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::BackpressureAction;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;
use wire::Payload;

use crate::ipc::{self as shm, IpcNode};
use crate::transport::{Batch, Filled, Loan, NodeLink, RecvLink, SendLink};
use crate::{ipc_err, signal, BusError};

/// The publish-subscribe service of edge `service` (the launcher created it).
fn edge<P: Payload>(
    node: &IpcNode,
    port: &str,
    service: &str,
) -> Result<publish_subscribe::PortFactory<ipc::Service, [P::Item], P::Header>, BusError> {
    node.node
        .service_builder(&shm::service_name(&shm::edge_service(service))?)
        .publish_subscribe::<[P::Item]>()
        .user_header::<P::Header>()
        .open()
        .map_err(|e| BusError::Port {
            port: port.into(),
            problem: format!("opening '{service}': {e:?}"),
        })
}

/// The event service on which edge `service`'s subscribers acknowledge hellos.
fn acks(
    node: &IpcNode,
    service: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, BusError> {
    node.node
        .service_builder(&shm::service_name(&shm::ack_service(service))?)
        .event()
        .open()
        .map_err(ipc_err)
}

impl NodeLink for IpcNode {
    fn wait(&self, timeout: Duration) -> Result<(), BusError> {
        IpcNode::wait(self, timeout)
    }

    fn stop_requested(&self) -> bool {
        signal::stop_requested() || self.control_stop_seen()
    }
}

/// The publisher of one edge, with the listener of its acks and the waker
/// of its consumer.
pub(crate) struct IpcSender<P: Payload> {
    port: String,
    publisher: Publisher<ipc::Service, [P::Item], P::Header>,
    factory: publish_subscribe::PortFactory<ipc::Service, [P::Item], P::Header>,
    ack: Listener<ipc::Service>,
    waker: Option<Notifier<ipc::Service>>,
}

impl<P: Payload> IpcSender<P> {
    /// Opens edge `service` (created by the launcher) for port `port`;
    /// `wake`: the consumer's instance, if the run named it. A full consumer
    /// blocks a send for at most `backpressure_timeout`, unless the edge is
    /// `live`: then the batch is not delivered to it.
    pub(crate) fn open(
        node: &Rc<IpcNode>,
        port: &str,
        service: &str,
        wake: &str,
        backpressure_timeout: Duration,
        live: bool,
    ) -> Result<IpcSender<P>, BusError> {
        let factory = edge::<P>(node, port, service)?;
        let builder = factory
            .publisher_builder()
            // Sized for the largest batch up front: a segment that grows
            // later races with subscribers mapping it (seen as a lost batch).
            .initial_max_slice_len(P::MAX_BATCH)
            .allocation_strategy(AllocationStrategy::PowerOfTwo);
        let publisher = match live {
            true => builder.backpressure_strategy(BackpressureStrategy::DiscardData),
            false => builder
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                    if signal::stop_requested() || info.elapsed_time > backpressure_timeout {
                        BackpressureAction::DiscardDataAndFail
                    } else {
                        if info.retries > 1000 {
                            // Not a busy spin: a full subscriber is a slow consumer.
                            std::thread::sleep(Duration::from_micros(50));
                        }
                        BackpressureAction::Retry
                    }
                }),
        }
        .create()
        .map_err(ipc_err)?;
        let ack = acks(node, service)?
            .listener_builder()
            .create()
            .map_err(ipc_err)?;
        let waker = if wake.is_empty() {
            None
        } else {
            Some(node.waker(wake)?)
        };
        Ok(IpcSender {
            port: port.to_string(),
            publisher,
            factory,
            ack,
            waker,
        })
    }
}

impl<P: Payload> SendLink<P> for IpcSender<P> {
    fn subscribers(&self) -> Option<usize> {
        Some(self.factory.dynamic_config().number_of_subscribers())
    }

    fn wait_ack(&mut self, publisher: u32, timeout: Duration) -> bool {
        let mut acked = false;
        // Blocks on the ack event (not a sleep): the subscriber notifies it.
        let _ = self.ack.timed_wait(
            |a| {
                if a.id.as_value() == publisher as usize {
                    acked = true;
                }
            },
            timeout,
        );
        acked
    }

    fn loan(&mut self, len: usize) -> Result<Loan<P>, BusError> {
        Ok(Loan::Shared(
            self.publisher.loan_slice_uninit(len).map_err(ipc_err)?,
        ))
    }

    fn publish(&mut self, message: Filled<P>) -> Result<(), BusError> {
        let Filled::Shared(sample) = message else {
            unreachable!("an iceoryx2 edge sends only what it lent");
        };
        let start = Instant::now();
        sample.send().map_err(|e| {
            if signal::stop_requested() {
                BusError::Stopped
            } else {
                let seconds = start.elapsed().as_secs_f64();
                BusError::Port {
                    port: self.port.clone(),
                    problem: format!(
                        "no subscriber took data for {seconds:.1} s ({e:?}); is the consumer alive?"
                    ),
                }
            }
        })?;
        if let Some(w) = &self.waker {
            let _ = w.notify();
        }
        Ok(())
    }
}

/// The subscriber of one edge, with the notifier of its acks.
pub(crate) struct IpcReceiver<P: Payload> {
    sub: Subscriber<ipc::Service, [P::Item], P::Header>,
    ack: Notifier<ipc::Service>,
}

impl<P: Payload> IpcReceiver<P> {
    pub(crate) fn open(
        node: &Rc<IpcNode>,
        port: &str,
        service: &str,
    ) -> Result<IpcReceiver<P>, BusError> {
        let sub = edge::<P>(node, port, service)?
            .subscriber_builder()
            .buffer_size(shm::SUBSCRIBER_BUFFER)
            .create()
            .map_err(ipc_err)?;
        // Receive once right away: iceoryx2 connects a subscriber on receive.
        let _ = sub.receive();
        let ack = acks(node, service)?
            .notifier_builder()
            .create()
            .map_err(ipc_err)?;
        Ok(IpcReceiver { sub, ack })
    }
}

impl<P: Payload> RecvLink<P> for IpcReceiver<P> {
    fn receive(&mut self) -> Result<Option<Batch<P>>, BusError> {
        Ok(self.sub.receive().map_err(ipc_err)?.map(Batch::Shared))
    }

    fn ack(&mut self, publisher: u32) {
        let _ = self
            .ack
            .notify_with_custom_event_id(EventId::new(publisher as usize));
    }
}
