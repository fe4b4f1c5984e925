//! The seam between the stream protocol ([`crate::port`]) and what carries
//! its messages. A transport moves messages — a header whose [`Envelope`]
//! says data, hello or end, and a slice of items — along one edge, and wakes
//! the node at the other end; the protocol (hellos and their acks, sequence
//! numbers, end of stream, checksums, counters) is written once above it.
//!
//! Two transports implement it: iceoryx2 shared memory between processes
//! ([`crate::ipc_links`]) and crossbeam channels between the threads of one
//! process ([`crate::local`]). A transport to another host implements the
//! same three traits.
//!
//! [`Envelope`]: wire::Envelope

use std::cell::RefCell;
use std::mem::MaybeUninit;
use std::rc::{Rc, Weak};
use std::time::Duration;

use iceoryx2::prelude::ipc;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use wire::Payload;

use crate::BusError;

/// What a node asks of its transport, whatever the port.
pub(crate) trait NodeLink {
    /// Block until any input of this node may have data, a stop, or `timeout`.
    fn wait(&self, timeout: Duration) -> Result<(), BusError>;
    /// A stop was requested (a signal, or the launcher).
    fn stop_requested(&self) -> bool;
}

/// The sending end of one edge.
pub(crate) trait SendLink<P: Payload> {
    /// How many subscribers are attached now, when the transport needs the
    /// hello handshake before data (a late subscriber misses what was sent
    /// before it attached); `None` when the edge exists whole from the start.
    fn subscribers(&self) -> Option<usize>;
    /// Wait up to `timeout` for a subscriber's acknowledgement of the hello
    /// of `publisher`; whether it came.
    fn wait_ack(&mut self, publisher: u32, timeout: Duration) -> bool;
    /// A buffer for a message of `len` items, written in place.
    fn loan(&mut self, len: usize) -> Result<Loan<P>, BusError>;
    /// Send a written message and wake its consumer. Blocks while the
    /// consumer is full (backpressure), up to the node's limit.
    fn publish(&mut self, message: Filled<P>) -> Result<(), BusError>;
}

/// The receiving end of one edge.
pub(crate) trait RecvLink<P: Payload> {
    /// The next message of any kind, if one has arrived.
    fn receive(&mut self) -> Result<Option<Batch<P>>, BusError>;
    /// Acknowledge the hello of `publisher`.
    fn ack(&mut self, publisher: u32);
}

/// A received message: read in place from shared memory, or owned.
pub enum Batch<P: Payload> {
    Shared(Sample<ipc::Service, [P::Item], P::Header>),
    Owned {
        header: P::Header,
        items: Vec<P::Item>,
    },
}

impl<P: Payload> Batch<P> {
    pub fn header(&self) -> &P::Header {
        match self {
            Batch::Shared(s) => s.user_header(),
            Batch::Owned { header, .. } => header,
        }
    }

    pub fn items(&self) -> &[P::Item] {
        match self {
            Batch::Shared(s) => s.payload(),
            Batch::Owned { items, .. } => items,
        }
    }
}

/// A buffer lent by a transport for one outgoing message.
pub(crate) enum Loan<P: Payload> {
    /// A loaned shared-memory sample (zero copy).
    Shared(SampleMutUninit<ipc::Service, [MaybeUninit<P::Item>], P::Header>),
    /// An owned buffer, empty, with room for the message.
    Owned(Vec<P::Item>),
}

impl<P: Payload> Loan<P> {
    /// The message, its items copied from `items`.
    pub(crate) fn copy_from(self, items: &[P::Item]) -> Filled<P> {
        match self {
            Loan::Shared(s) => Filled::Shared(s.write_from_slice(items)),
            Loan::Owned(_) => Filled::Owned {
                header: P::Header::default(),
                items: items.to_vec(),
            },
        }
    }

    /// The message of `len` items, written by `fill` over default items.
    pub(crate) fn fill_with(self, len: usize, fill: impl FnOnce(&mut [P::Item])) -> Filled<P> {
        match self {
            Loan::Shared(s) => {
                let mut s = s.write_from_fn(|_| P::Item::default());
                fill(s.payload_mut());
                Filled::Shared(s)
            }
            Loan::Owned(_) => {
                let mut items = vec![P::Item::default(); len];
                fill(&mut items);
                Filled::Owned {
                    header: P::Header::default(),
                    items,
                }
            }
        }
    }
}

/// An outgoing message, written.
pub(crate) enum Filled<P: Payload> {
    Shared(SampleMut<ipc::Service, [P::Item], P::Header>),
    Owned {
        header: P::Header,
        items: Vec<P::Item>,
    },
}

impl<P: Payload> Filled<P> {
    pub(crate) fn items(&self) -> &[P::Item] {
        match self {
            Filled::Shared(s) => s.payload(),
            Filled::Owned { items, .. } => items,
        }
    }

    pub(crate) fn set_header(&mut self, h: P::Header) {
        match self {
            Filled::Shared(s) => *s.user_header_mut() = h,
            Filled::Owned { header, .. } => *header = h,
        }
    }
}

/// Something that takes in what has arrived on an input without handing it
/// out yet (see [`crate::Input::pump`]).
pub(crate) trait Pump {
    fn pump(&self) -> Result<(), BusError>;
}

/// The node-level part of the event loop: every input of a node, so that
/// while one of its outputs waits for a handshake the node still answers
/// the hellos of its own publishers (two nodes that feed each other greet
/// each other at once, and neither waits for the other forever). A stage
/// never has to do this itself.
#[derive(Default)]
pub(crate) struct NodeInputs {
    inputs: RefCell<Vec<Weak<dyn Pump>>>,
}

impl NodeInputs {
    pub(crate) fn add(&self, input: Weak<dyn Pump>) {
        let mut inputs = self.inputs.borrow_mut();
        inputs.retain(|i| i.strong_count() > 0);
        inputs.push(input);
    }

    /// Pump every open input of the node.
    pub(crate) fn pump_all(&self) -> Result<(), BusError> {
        let inputs: Vec<Rc<dyn Pump>> = self
            .inputs
            .borrow()
            .iter()
            .filter_map(Weak::upgrade)
            .collect();
        for input in inputs {
            input.pump()?;
        }
        Ok(())
    }
}
