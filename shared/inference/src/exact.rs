//! Exact max-product inference: min-fill elimination order, bucket
//! elimination in log space (the upward pass of a bucket tree), decoding by
//! back-substitution, and a downward pass for exact max-marginals.
//!
//! Tables are flat `Vec<f64>`; in every cluster the eliminated variable is the
//! last (fastest) dimension, so eliminating it is a contiguous block maximum,
//! and factor products are stride walks with no hashing.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::problem::Problem;

/// An elimination order of the hidden variables and what it costs.
#[derive(Debug, Clone)]
pub(crate) struct Ordering {
    pub order: Vec<usize>,
    /// Largest cluster size minus one.
    pub induced_width: usize,
    /// Entries of the largest cluster table (saturating).
    pub max_cluster_entries: usize,
    /// False when the order was given up at a [`WidthLimit`]: `order` is
    /// then a prefix, and the two costs are lower bounds past the limit.
    pub complete: bool,
}

/// Where an elimination order stops being worth finishing: past either
/// bound nothing exact will use it. The order's width and table size only
/// grow as it goes, so the first step past a bound decides.
#[derive(Debug, Clone, Copy)]
pub(crate) struct WidthLimit {
    pub max_induced_width: usize,
    pub max_table_entries: usize,
}

impl WidthLimit {
    fn exceeded(&self, width: usize, entries: usize) -> bool {
        width > self.max_induced_width || entries > self.max_table_entries
    }
}

/// Greedy min-fill order (ties: fewer neighbours, then lower index).
#[cfg(test)]
pub(crate) fn min_fill_order(p: &Problem) -> Ordering {
    min_fill_order_within(p, None)
}

/// [`min_fill_order`], given up as soon as it passes `limit`. On a wide
/// network (a real building's whole corridor) the last steps of a min-fill
/// order, among hundreds of densely joined variables, cost far more than
/// the approximate solve that a too-wide order leads to.
pub(crate) fn min_fill_order_within(p: &Problem, limit: Option<WidthLimit>) -> Ordering {
    let n = p.n();
    let hidden: Vec<bool> = p.observed.iter().map(|o| o.is_none()).collect();
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    for f in &p.factors {
        for (a, &u) in f.vars.iter().enumerate() {
            for &w in &f.vars[a + 1..] {
                adj[u].push(w);
                adj[w].push(u);
            }
        }
    }
    for a in adj.iter_mut() {
        a.sort_unstable();
        a.dedup();
    }
    let mut mark = vec![usize::MAX; n];
    let fill = |v: usize, adj: &[Vec<usize>], mark: &mut [usize]| -> usize {
        let nb = &adj[v];
        let mut missing = 0;
        for (i, &a) in nb.iter().enumerate() {
            for &b in &adj[a] {
                mark[b] = a;
            }
            for &b in &nb[i + 1..] {
                if mark[b] != a {
                    missing += 1;
                }
            }
        }
        missing
    };
    let mut score = vec![(0usize, 0usize); n];
    let mut heap = BinaryHeap::new();
    for v in 0..n {
        if hidden[v] {
            score[v] = (fill(v, &adj, &mut mark), adj[v].len());
            heap.push(Reverse((score[v], v)));
        }
    }
    let mut eliminated = vec![false; n];
    let mut order = Vec::new();
    let mut width = 0;
    let mut max_entries = 1usize;
    let mut touched = Vec::new();
    let mut stamp = vec![usize::MAX; n];
    while let Some(Reverse((s, v))) = heap.pop() {
        if eliminated[v] || s != score[v] {
            continue;
        }
        eliminated[v] = true;
        order.push(v);
        let nb = std::mem::take(&mut adj[v]);
        width = width.max(nb.len());
        let entries = nb
            .iter()
            .fold(p.cards[v], |acc, &u| acc.saturating_mul(p.cards[u]));
        max_entries = max_entries.max(entries);
        if limit.is_some_and(|l| l.exceeded(width, max_entries)) {
            return Ordering {
                order,
                induced_width: width,
                max_cluster_entries: max_entries,
                complete: false,
            };
        }
        // Connect the neighbours pairwise and drop v.
        for &a in &nb {
            let list = &mut adj[a];
            if let Ok(pos) = list.binary_search(&v) {
                list.remove(pos);
            }
            for &b in &nb {
                if b != a {
                    if let Err(pos) = list.binary_search(&b) {
                        list.insert(pos, b);
                    }
                }
            }
        }
        // Fill scores change for the neighbours and their neighbours.
        touched.clear();
        let round = order.len();
        for &a in &nb {
            if stamp[a] != round {
                stamp[a] = round;
                touched.push(a);
            }
            for &b in &adj[a] {
                if stamp[b] != round {
                    stamp[b] = round;
                    touched.push(b);
                }
            }
        }
        for &u in &touched {
            let s = (fill(u, &adj, &mut mark), adj[u].len());
            if s != score[u] {
                score[u] = s;
                heap.push(Reverse((s, u)));
            }
        }
    }
    Ordering {
        order,
        induced_width: width,
        max_cluster_entries: max_entries,
        complete: true,
    }
}

/// Result of exact inference.
#[derive(Debug, Clone)]
pub(crate) struct ExactResult {
    /// Every variable, evidence included.
    pub assignment: Vec<usize>,
    pub log_prob: f64,
    /// Unnormalised log max-marginals per variable (empty if not asked).
    pub log_max_marginals: Vec<Vec<f64>>,
}

struct Bucket {
    /// Cluster variables; the eliminated variable is last.
    vars: Vec<usize>,
    table: Vec<f64>,
    /// Message to the parent: `vars` minus the last, same order.
    message: Vec<f64>,
    parent: Option<usize>,
}

/// Entries of the inner block [`add_inputs`] walks without an odometer step.
const INNER_BLOCK: usize = 64;

/// The inner block of a table over `dims`: the fastest dims from `outer` on,
/// at least [`INNER_BLOCK`] entries (or the whole table); returns `(outer, entries)`.
fn block_layout(dims: &[usize]) -> (usize, usize) {
    let mut outer = dims.len();
    let mut block = 1usize;
    while outer > 0 && block < INNER_BLOCK {
        outer -= 1;
        block *= dims[outer];
    }
    (outer, block)
}

/// Offsets in an input with strides `st` of the entries of one block, row-major.
fn block_offsets(dims: &[usize], st: &[usize], outer: usize) -> Vec<usize> {
    let block: usize = dims[outer..].iter().product();
    let mut off = Vec::with_capacity(block);
    off.push(0usize);
    // Row-major: each dim (slowest first) replicates what is there so far.
    for j in outer..dims.len() {
        let prev = off.len();
        off.resize(prev * dims[j], 0);
        for i in (0..prev).rev() {
            let o = off[i];
            for k in 0..dims[j] {
                off[i * dims[j] + k] = o + k * st[j];
            }
        }
    }
    off
}

/// `out[sep] = max(out[sep], belief - up[sep])` over a table `belief` over
/// `dims`, where `sep` indexes a sub-scope with strides `st` (the message from
/// a cluster to a child, `up` being the child's own message). Where `up` is
/// -inf the child's entries are all -inf, so any value works; -inf avoids
/// -inf - -inf = NaN.
fn max_minus_into(
    out: &mut [f64],
    up: &[f64],
    belief: &[f64],
    dims: &[usize],
    st: &[usize],
    counter: &mut Vec<usize>,
) {
    let (outer, block) = if belief.len() < SMALL_TABLE {
        // Small: an odometer step per entry is cheaper than block set-up.
        (dims.len(), 1)
    } else {
        block_layout(dims)
    };
    let off = block_offsets(dims, st, outer);
    counter.clear();
    counter.resize(outer, 0);
    let mut ix = 0usize;
    for row in belief.chunks_exact(block) {
        for (&val, &o) in row.iter().zip(&off) {
            let u = up[ix + o];
            let t = if u == f64::NEG_INFINITY {
                f64::NEG_INFINITY
            } else {
                val - u
            };
            if t > out[ix + o] {
                out[ix + o] = t;
            }
        }
        odometer_step(counter, dims, st, &mut ix);
    }
}

/// Advances the odometer `counter` over the first `counter.len()` of `dims`
/// by one entry (the last of them fastest), moving `ix` by the strides `st`.
#[inline]
fn odometer_step(counter: &mut [usize], dims: &[usize], st: &[usize], ix: &mut usize) {
    let mut j = counter.len();
    while j > 0 {
        j -= 1;
        counter[j] += 1;
        *ix += st[j];
        if counter[j] < dims[j] {
            break;
        }
        *ix -= st[j] * dims[j];
        counter[j] = 0;
    }
}

/// `belief - up` over the child's separator when that separator holds every
/// variable of the cluster (so the max of [`max_minus_into`] is over one
/// entry): walked in the separator's order, with the strides `belief_st` of
/// its dims `dims` in the belief. Where `up` is -inf the result is -inf.
fn minus_permuted(
    up: &[f64],
    belief: &[f64],
    dims: &[usize],
    belief_st: &[usize],
    counter: &mut Vec<usize>,
) -> Vec<f64> {
    let (outer, block) = block_layout(dims);
    let off = block_offsets(dims, belief_st, outer);
    let mut out = Vec::with_capacity(up.len());
    counter.clear();
    counter.resize(outer, 0);
    let mut ix = 0usize;
    for ups in up.chunks_exact(block) {
        let src = &belief[ix..];
        out.extend(ups.iter().zip(&off).map(|(&u, &o)| {
            if u == f64::NEG_INFINITY {
                f64::NEG_INFINITY
            } else {
                src[o] - u
            }
        }));
        odometer_step(counter, dims, belief_st, &mut ix);
    }
    out
}

/// Maximum of each run of `c` entries (no NaN in the tables: plain compares).
fn row_maxima(table: &[f64], c: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(table.len() / c.max(1));
    push_row_maxima(&mut out, table, c);
    out
}

/// Appends the maximum of each run of `c` entries of `rows` to `out`.
fn push_row_maxima(out: &mut Vec<f64>, rows: &[f64], c: usize) {
    let max = |m: f64, x: f64| if x > m { x } else { m };
    match c {
        2 => out.extend(rows.chunks_exact(2).map(|r| max(r[0], r[1]))),
        3 => out.extend(rows.chunks_exact(3).map(|r| max(max(r[0], r[1]), r[2]))),
        _ => out.extend(
            rows.chunks_exact(c)
                .map(|r| r.iter().copied().fold(f64::NEG_INFINITY, max)),
        ),
    }
}

/// How one input of a cluster table is read within an inner block.
enum BlockRead {
    /// None of its variables in the block: one value for the whole block.
    Scalar,
    /// The block is a contiguous run of the input.
    Contiguous,
    /// Offsets of the block's entries in the input.
    Gather(Vec<usize>),
    /// A small input gathered ahead: the block at input index `ix` is
    /// `expanded[ix * block..][..block]`.
    Expanded(Vec<f64>),
}

/// Tables smaller than this are walked row by row ([`add_rows`]).
const SMALL_TABLE: usize = 4 * INNER_BLOCK;

/// Largest table (input entries x block entries) gathered ahead.
const EXPANDED_ENTRIES: usize = 1 << 13;

/// Adds every input `(strides along the cluster dims, values)` into `out`
/// (over dims `dims`, last dim fastest).
///
/// The fastest dims form an inner block of at least [`INNER_BLOCK`] entries
/// (cluster dims are mostly 2 or 3 values; an odometer step per 3 entries
/// would cost more than the additions), and all inputs are added block by
/// block, so the block stays in cache instead of the whole table being
/// streamed once per input.
#[cfg(test)]
fn add_inputs(
    out: &mut Vec<f64>,
    dims: &[usize],
    inputs: &[(Vec<usize>, &[f64])],
    counter: &mut Vec<usize>,
) {
    let len = out.len();
    add_inputs_blocked(out, None, len, dims, inputs, counter, |_| {});
}

/// [`add_inputs`], and more:
/// - with `src`, `out` starts empty and grows to `len` entries, entry `e`
///   starting as `src[e % src.len()]` (a table repeated along its slower
///   dims): each block is copied from `src` and gets its inputs while it is
///   in cache, instead of the repeated table being written in one pass and
///   read back in another. `src.len()` must be a multiple of the block
///   ([`fills_by_blocks`]).
/// - `on_block` sees each finished block, in order (the bucket's message is
///   taken from it while it is in cache).
fn add_inputs_blocked(
    out: &mut Vec<f64>,
    src: Option<&[f64]>,
    len: usize,
    dims: &[usize],
    inputs: &[(Vec<usize>, &[f64])],
    counter: &mut Vec<usize>,
    mut on_block: impl FnMut(&[f64]),
) {
    let (outer, block) = block_layout(dims);
    if len < SMALL_TABLE || inputs.is_empty() {
        if let Some(src) = src {
            out.extend_from_slice(src);
            repeat_to(out, len);
        }
        for (st, vals) in inputs {
            add_rows(out, dims, st, vals, counter);
        }
        on_block(out);
        return;
    }
    debug_assert!(src.is_none_or(|s| s.len() % block == 0));
    // Gathering ahead pays only when the expanded rows are reused.
    let reads: Vec<BlockRead> = inputs
        .iter()
        .map(|(st, vals)| {
            if st[outer..].iter().all(|&s| s == 0) {
                return BlockRead::Scalar;
            }
            let off = block_offsets(dims, st, outer);
            if off.iter().enumerate().all(|(i, &o)| o == i) {
                BlockRead::Contiguous
            } else if vals.len() * block <= EXPANDED_ENTRIES.min(len / 4) {
                let last = *off.iter().max().unwrap_or(&0);
                let mut e = vec![0.0; vals.len() * block];
                for ix in 0..vals.len().saturating_sub(last) {
                    for (x, &o) in e[ix * block..(ix + 1) * block].iter_mut().zip(&off) {
                        *x = vals[ix + o];
                    }
                }
                BlockRead::Expanded(e)
            } else {
                BlockRead::Gather(off)
            }
        })
        .collect();
    let mut idx = vec![0usize; inputs.len()];
    counter.clear();
    counter.resize(outer, 0);
    let mut base = 0usize;
    while base < len {
        if let Some(src) = src {
            let from = base % src.len();
            out.extend_from_slice(&src[from..from + block]);
        }
        let row = &mut out[base..base + block];
        for ((read, (_, vals)), &ix) in reads.iter().zip(inputs).zip(&idx) {
            match read {
                BlockRead::Scalar => {
                    let x = vals[ix];
                    for r in row.iter_mut() {
                        *r += x;
                    }
                }
                BlockRead::Contiguous => {
                    for (r, &x) in row.iter_mut().zip(&vals[ix..ix + block]) {
                        *r += x;
                    }
                }
                BlockRead::Gather(off) => {
                    let src = &vals[ix..];
                    for (r, &o) in row.iter_mut().zip(off) {
                        *r += src[o];
                    }
                }
                BlockRead::Expanded(e) => {
                    for (r, &x) in row.iter_mut().zip(&e[ix * block..(ix + 1) * block]) {
                        *r += x;
                    }
                }
            }
        }
        on_block(row);
        base += block;
        let mut j = outer;
        while j > 0 {
            j -= 1;
            counter[j] += 1;
            if counter[j] < dims[j] {
                for (ix, (st, _)) in idx.iter_mut().zip(inputs) {
                    *ix += st[j];
                }
                break;
            }
            for (ix, (st, _)) in idx.iter_mut().zip(inputs) {
                *ix -= st[j] * (dims[j] - 1);
            }
            counter[j] = 0;
        }
    }
}

/// Whether a table over `dims` can be grown block by block from a table
/// over `dims[k..]` ([`add_inputs_blocked`] with a source): the inner block
/// must lie within those dims.
fn fills_by_blocks(dims: &[usize], k: usize) -> bool {
    let len: usize = dims.iter().product();
    len >= SMALL_TABLE && block_layout(dims).0 >= k
}

/// The table over `dims` (last dim fastest) holding the sum of `inputs`
/// (each: strides along `dims`, values), and the maximum of each of its
/// rows (runs of the last dim): the bucket's message.
///
/// Built from the fastest dims outward: an input whose slowest dim is `j` is
/// constant along dims `..j`, so it is added once into the table over dims
/// `j..`, which is then repeated along the slower dims. In a clique's
/// bucket every pairwise factor (u, v) reaches only from u's dim on, and the
/// whole bucket costs a few passes over the table instead of one per factor.
/// Repeating and adding are one pass (the repeated block is copied and gets
/// its inputs while in cache), and so is the message at the last level.
fn cluster_table(
    dims: &[usize],
    inputs: &[(Vec<usize>, &[f64])],
    counter: &mut Vec<usize>,
) -> (Vec<f64>, Vec<f64>) {
    let m = dims.len();
    let c = dims.last().copied().unwrap_or(1);
    let mut suffix = vec![1usize; m + 1];
    for j in (0..m).rev() {
        suffix[j] = suffix[j + 1] * dims[j];
    }
    let level = |st: &[usize]| st.iter().position(|&s| s != 0).unwrap_or(m);
    // `table` holds the sum of the inputs of levels >= `built`, over dims
    // `built..`; each level with inputs grows it along its dims.
    let mut table: Vec<f64> = Vec::new();
    let mut message: Option<Vec<f64>> = None;
    let mut built = m + 1;
    let mut level_inputs: Vec<(Vec<usize>, &[f64])> = Vec::new();
    for j in (0..=m).rev() {
        level_inputs.clear();
        level_inputs.extend(
            inputs
                .iter()
                .filter(|(st, _)| level(st) == j)
                .map(|(st, vals)| (st[j..].to_vec(), *vals)),
        );
        if level_inputs.is_empty() {
            continue;
        }
        if j == m {
            table.push(level_inputs.iter().fold(0.0, |t, (_, vals)| t + vals[0]));
            built = j;
            continue;
        }
        // The last level takes the message from its blocks as they are done.
        let mut maxima = Vec::new();
        let on_block = |row: &[f64]| {
            if j == 0 {
                push_row_maxima(&mut maxima, row, c);
            }
        };
        // The table so far is the source of this level's (repeated along
        // its slower dims): copied block by block where blocks allow it,
        // else repeated in place first.
        let src = if built > m {
            table.resize(suffix[j], 0.0);
            None
        } else if fills_by_blocks(&dims[j..], built - j) {
            let src = std::mem::take(&mut table);
            table.reserve_exact(suffix[j]);
            Some(src)
        } else {
            repeat_to(&mut table, suffix[j]);
            None
        };
        add_inputs_blocked(
            &mut table,
            src.as_deref(),
            suffix[j],
            &dims[j..],
            &level_inputs,
            counter,
            on_block,
        );
        built = j;
        if j == 0 {
            message = Some(maxima);
        }
    }
    if built > m {
        table.push(0.0);
    }
    repeat_to(&mut table, suffix[0]);
    let message = message.unwrap_or_else(|| row_maxima(&table, c));
    (table, message)
}

/// Repeats `table` until it has `want` entries (its length divides `want`).
fn repeat_to(table: &mut Vec<f64>, want: usize) {
    while table.len() < want {
        let n = table.len().min(want - table.len());
        table.extend_from_within(..n);
    }
}

/// Adds `vals` (over a scope whose strides along the cluster dims are `st`)
/// into `out` (over dims `dims`, last dim contiguous), a row of the last dim
/// at a time: for small tables, where [`add_inputs`]' block set-up would cost
/// more than it saves.
fn add_rows(out: &mut [f64], dims: &[usize], st: &[usize], vals: &[f64], counter: &mut Vec<usize>) {
    let d = dims.len();
    let c = dims[d - 1];
    let sl = st[d - 1];
    counter.clear();
    counter.resize(d, 0);
    let mut idx = 0usize;
    let mut base = 0usize;
    let len = out.len();
    while base < len {
        let row = &mut out[base..base + c];
        if sl == 0 {
            let x = vals[idx];
            for r in row.iter_mut() {
                *r += x;
            }
        } else if sl == 1 {
            for (r, &x) in row.iter_mut().zip(&vals[idx..idx + c]) {
                *r += x;
            }
        } else {
            for (k, r) in row.iter_mut().enumerate() {
                *r += vals[idx + k * sl];
            }
        }
        base += c;
        odometer_step(&mut counter[..d - 1], dims, st, &mut idx);
    }
}

/// Strides of a sub-scope along the dims of `full` (0 where absent), using a
/// scratch array indexed by variable that is left all-zero afterwards.
fn strides_along(full: &[usize], sub: &[usize], cards: &[usize], slot: &mut [usize]) -> Vec<usize> {
    let mut acc = 1;
    for &v in sub.iter().rev() {
        slot[v] = acc;
        acc *= cards[v];
    }
    let st = full.iter().map(|&v| slot[v]).collect();
    for &v in sub {
        slot[v] = 0;
    }
    st
}

/// Exact MAP by bucket elimination along `ord`; `None` if every assignment has
/// probability zero.
pub(crate) fn solve_exact(p: &Problem, ord: &Ordering, max_marginals: bool) -> Option<ExactResult> {
    let n = p.n();
    let cards = &p.cards;
    let mut pos = vec![usize::MAX; n];
    for (i, &v) in ord.order.iter().enumerate() {
        pos[v] = i;
    }
    let nb = ord.order.len();
    // Factors go to the bucket of their first-eliminated variable.
    let mut bucket_factors: Vec<Vec<usize>> = vec![Vec::new(); nb];
    for (fi, f) in p.factors.iter().enumerate() {
        let b = f
            .vars
            .iter()
            .map(|&v| pos[v])
            .min()
            .expect("factors have hidden variables");
        bucket_factors[b].push(fi);
    }
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); nb];
    let mut buckets: Vec<Bucket> = Vec::with_capacity(nb);
    let mut mark = vec![usize::MAX; n];
    let mut slot = vec![0usize; n];
    let mut counter = Vec::new();
    let mut total = p.constant;
    for i in 0..nb {
        let v = ord.order[i];
        // Cluster scope: union of inputs, eliminated variable last.
        let mut vars = Vec::new();
        mark[v] = i;
        let mut add_vars = |scope: &[usize], vars: &mut Vec<usize>| {
            for &u in scope {
                if mark[u] != i {
                    mark[u] = i;
                    vars.push(u);
                }
            }
        };
        for &fi in &bucket_factors[i] {
            add_vars(&p.factors[fi].vars, &mut vars);
        }
        for &c in &children[i] {
            let cv = &buckets[c].vars;
            add_vars(&cv[..cv.len() - 1], &mut vars);
        }
        vars.push(v);
        let dims: Vec<usize> = vars.iter().map(|&u| cards[u]).collect();
        let size: usize = dims.iter().product();
        let mut inputs: Vec<(Vec<usize>, &[f64])> = Vec::new();
        for &fi in &bucket_factors[i] {
            let f = &p.factors[fi];
            let st = strides_along(&vars, &f.vars, cards, &mut slot);
            inputs.push((st, &f.vals));
        }
        for &c in &children[i] {
            let cv = &buckets[c].vars;
            let st = strides_along(&vars, &cv[..cv.len() - 1], cards, &mut slot);
            inputs.push((st, &buckets[c].message));
        }
        let (table, message) = cluster_table(&dims, &inputs, &mut counter);
        debug_assert_eq!(table.len(), size);
        drop(inputs);
        let parent = vars[..vars.len() - 1].iter().map(|&u| pos[u]).min();
        match parent {
            Some(pb) => children[pb].push(i),
            None => total += message[0],
        }
        buckets.push(Bucket {
            vars,
            table,
            message,
            parent,
        });
    }
    if total == f64::NEG_INFINITY || total.is_nan() {
        return None;
    }
    // Back-substitution in reverse elimination order.
    let mut x: Vec<usize> = p.observed.iter().map(|o| o.unwrap_or(0)).collect();
    for i in (0..nb).rev() {
        let b = &buckets[i];
        let d = b.vars.len();
        let mut base = 0;
        for j in 0..d - 1 {
            base = base * cards[b.vars[j]] + x[b.vars[j]];
        }
        let cv = cards[b.vars[d - 1]];
        let row = &b.table[base * cv..base * cv + cv];
        let mut best = 0;
        for k in 1..cv {
            if row[k] > row[best] {
                best = k;
            }
        }
        x[b.vars[d - 1]] = best;
    }
    let log_max_marginals = if max_marginals {
        downward_pass(p, &mut buckets, &mut slot)
    } else {
        Vec::new()
    };
    Some(ExactResult {
        assignment: x,
        log_prob: total,
        log_max_marginals,
    })
}

/// Downward messages and the max-marginal of each bucket's variable.
fn downward_pass(p: &Problem, buckets: &mut [Bucket], slot: &mut [usize]) -> Vec<Vec<f64>> {
    let cards = &p.cards;
    let nb = buckets.len();
    // down[i] is over the scope of buckets[i].message.
    let mut down: Vec<Vec<f64>> = vec![Vec::new(); nb];
    let mut mm: Vec<Vec<f64>> = p.observed.iter().map(|_| Vec::new()).collect();
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); nb];
    for (i, b) in buckets.iter().enumerate() {
        if let Some(pb) = b.parent {
            children[pb].push(i);
        }
    }
    let mut counter = Vec::new();
    for i in (0..nb).rev() {
        // Children come before their parent in elimination order.
        let (before, rest) = buckets.split_at_mut(i);
        let b = &mut rest[0];
        let d = b.vars.len();
        let dims: Vec<usize> = b.vars.iter().map(|&u| cards[u]).collect();
        // Belief of the cluster: its table plus the message from the parent.
        // That message is over `vars[..d - 1]`, which index the table's rows
        // in the same order, so row r gets `down[i][r]`. Decoding is done:
        // the belief replaces the table in place, and a leaf (no child to
        // send to) does not store it at all.
        let cv = dims[d - 1];
        let leaf = children[i].is_empty();
        let from_parent = b.parent.map(|_| std::mem::take(&mut down[i]));
        debug_assert!(from_parent
            .as_ref()
            .is_none_or(|f| f.len() * cv == b.table.len()));
        let m = match cv {
            2 => belief_column_maxima::<2>(&mut b.table, from_parent.as_deref(), !leaf).to_vec(),
            3 => belief_column_maxima::<3>(&mut b.table, from_parent.as_deref(), !leaf).to_vec(),
            _ => belief_column_maxima_any(&mut b.table, cv, from_parent.as_deref(), !leaf),
        };
        mm[b.vars[d - 1]] = m;
        // Messages to the children: belief minus the child's own message,
        // maximised onto the child's separator.
        let belief = &b.table;
        for &c in &children[i] {
            let cb = &before[c];
            let sep = &cb.vars[..cb.vars.len() - 1];
            down[c] = if cb.message.len() == belief.len() {
                // The separator is the whole cluster (a clique's chain of
                // buckets): each entry of the message has one belief entry.
                let sep_dims: Vec<usize> = sep.iter().map(|&u| cards[u]).collect();
                let belief_st = strides_along(sep, &b.vars, cards, slot);
                minus_permuted(&cb.message, belief, &sep_dims, &belief_st, &mut counter)
            } else {
                let st = strides_along(&b.vars, sep, cards, slot);
                let mut out = vec![f64::NEG_INFINITY; cb.message.len()];
                max_minus_into(&mut out, &cb.message, belief, &dims, &st, &mut counter);
                out
            };
        }
        // Its children have their messages: the table is not needed again.
        b.table = Vec::new();
    }
    // Each bucket's max-marginal must also include the other components' optima.
    let roots: Vec<usize> = (0..nb).filter(|&i| buckets[i].parent.is_none()).collect();
    let root_total: f64 = roots.iter().map(|&r| buckets[r].message[0]).sum();
    let root_of = component_roots(buckets);
    for (i, b) in buckets.iter().enumerate() {
        let others = root_total - buckets[root_of[i]].message[0] + p.constant;
        for x in mm[*b.vars.last().unwrap()].iter_mut() {
            *x += others;
        }
    }
    // Observed variables: the overall optimum at their value.
    let best = root_total + p.constant;
    for (v, o) in p.observed.iter().enumerate() {
        if let Some(x) = o {
            mm[v] = vec![f64::NEG_INFINITY; cards[v]];
            mm[v][*x] = best;
        }
    }
    mm
}

/// Column maxima of a cluster's belief: its table plus, on each row, the
/// parent's message `down[row]` (no parent: the table itself). With `store`
/// the table becomes the belief (its children's messages are taken from it).
/// The cluster variable's `C` values stay in registers.
fn belief_column_maxima<const C: usize>(
    table: &mut [f64],
    down: Option<&[f64]>,
    store: bool,
) -> [f64; C] {
    let max = |m: f64, x: f64| if x > m { x } else { m };
    let mut m = [f64::NEG_INFINITY; C];
    match down {
        Some(down) if store => {
            for (row, &dr) in table.chunks_exact_mut(C).zip(down) {
                for k in 0..C {
                    row[k] += dr;
                    m[k] = max(m[k], row[k]);
                }
            }
        }
        Some(down) => {
            for (row, &dr) in table.chunks_exact(C).zip(down) {
                for k in 0..C {
                    m[k] = max(m[k], row[k] + dr);
                }
            }
        }
        None => {
            for row in table.chunks_exact(C) {
                for k in 0..C {
                    m[k] = max(m[k], row[k]);
                }
            }
        }
    }
    m
}

/// [`belief_column_maxima`] for any number of values.
fn belief_column_maxima_any(
    table: &mut [f64],
    c: usize,
    down: Option<&[f64]>,
    store: bool,
) -> Vec<f64> {
    let mut m = vec![f64::NEG_INFINITY; c];
    for (r, row) in table.chunks_exact_mut(c).enumerate() {
        let dr = down.map_or(0.0, |d| d[r]);
        for (mk, x) in m.iter_mut().zip(row) {
            let t = if down.is_some() { *x + dr } else { *x };
            if store {
                *x = t;
            }
            if t > *mk {
                *mk = t;
            }
        }
    }
    m
}

fn component_roots(buckets: &[Bucket]) -> Vec<usize> {
    let nb = buckets.len();
    let mut root = vec![0; nb];
    for i in (0..nb).rev() {
        root[i] = match buckets[i].parent {
            Some(pb) => root[pb],
            None => i,
        };
    }
    root
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testnets::SplitMix64;

    /// A bounded order is the full order's own start: finished and equal to
    /// it when the whole order is within the limit, given up (and the whole
    /// order past the limit) otherwise.
    #[test]
    fn an_order_given_up_at_its_limit_is_the_start_of_the_full_order() {
        let mut rng = SplitMix64::new(25);
        let (mut given_up, mut finished) = (0, 0);
        for case in 0..400 {
            let n = 4 + rng.below(40);
            let m = n + rng.below(3 * n);
            let net = crate::testnets::random_markov(&mut rng, n, m, 3, 3, false);
            let ev = crate::testnets::random_evidence(&mut rng, &net, 0.2);
            let p = crate::problem::build_problem(&net, &ev).expect("valid");
            let full = min_fill_order(&p);
            let limit = WidthLimit {
                max_induced_width: rng.below(8),
                max_table_entries: 1 << (2 + rng.below(12)),
            };
            let cut = min_fill_order_within(&p, Some(limit));
            let past = full.induced_width > limit.max_induced_width
                || full.max_cluster_entries > limit.max_table_entries;
            assert_eq!(cut.complete, !past, "case {case}");
            assert_eq!(cut.order[..], full.order[..cut.order.len()], "case {case}");
            if cut.complete {
                finished += 1;
                assert_eq!(cut.induced_width, full.induced_width, "case {case}");
                assert_eq!(cut.max_cluster_entries, full.max_cluster_entries);
            } else {
                given_up += 1;
                assert!(cut.order.len() <= full.order.len());
                assert!(
                    cut.induced_width > limit.max_induced_width
                        || cut.max_cluster_entries > limit.max_table_entries,
                    "case {case}: given up within the limit"
                );
                assert!(cut.induced_width <= full.induced_width);
            }
        }
        assert!(given_up > 50 && finished > 50, "{given_up} / {finished}");
    }

    /// Up to 8 dims of 1 to 4 values: (dims, cards, vars 0..d, entries).
    fn random_cluster(rng: &mut SplitMix64) -> (usize, Vec<usize>, Vec<usize>, usize) {
        let d = 1 + rng.below(8);
        let cards: Vec<usize> = (0..d).map(|_| 1 + rng.below(4)).collect();
        let size = cards.iter().product();
        (d, cards, (0..d).collect(), size)
    }

    /// A child's message of `n` entries, a tenth of them -inf (zero probability).
    fn message_with_zeros(rng: &mut SplitMix64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| {
                if rng.unit() < 0.1 {
                    f64::NEG_INFINITY
                } else {
                    rng.unit()
                }
            })
            .collect()
    }

    /// `max_minus_into` against its entry-by-entry definition, small and
    /// blocked tables, with -inf in the child's message.
    #[test]
    fn blocked_child_message_equals_entrywise_maximum() {
        let mut rng = SplitMix64::new(9);
        let mut counter = Vec::new();
        for case in 0..300 {
            let (d, cards, vars, size) = random_cluster(&mut rng);
            let sep: Vec<usize> = vars.iter().copied().filter(|_| rng.unit() < 0.6).collect();
            let n: usize = sep.iter().map(|&v| cards[v]).product();
            let up = message_with_zeros(&mut rng, n);
            let belief: Vec<f64> = (0..size).map(|_| rng.unit()).collect();
            let mut slot = vec![0usize; d];
            let st = strides_along(&vars, &sep, &cards, &mut slot);
            let mut got = vec![f64::NEG_INFINITY; n];
            max_minus_into(&mut got, &up, &belief, &cards, &st, &mut counter);
            let mut want = vec![f64::NEG_INFINITY; n];
            for (e, &b) in belief.iter().enumerate() {
                let mut x = vec![0usize; d];
                let mut r = e;
                for j in (0..d).rev() {
                    x[j] = r % cards[j];
                    r /= cards[j];
                }
                let k = sep.iter().fold(0, |a, &v| a * cards[v] + x[v]);
                let t = if up[k] == f64::NEG_INFINITY {
                    f64::NEG_INFINITY
                } else {
                    b - up[k]
                };
                want[k] = want[k].max(t);
            }
            assert_eq!(got, want, "case {case}");
        }
    }

    /// `minus_permuted` equals `max_minus_into` when the separator is the
    /// whole cluster, in any order of its variables.
    #[test]
    fn permuted_child_message_equals_the_maximum_over_one_entry() {
        let mut rng = SplitMix64::new(11);
        let mut counter = Vec::new();
        for case in 0..200 {
            let (d, cards, vars, size) = random_cluster(&mut rng);
            let mut sep = vars.clone();
            for k in (1..d).rev() {
                sep.swap(k, rng.below(k + 1));
            }
            let up = message_with_zeros(&mut rng, size);
            let belief: Vec<f64> = (0..size).map(|_| rng.unit()).collect();
            let mut slot = vec![0usize; d];
            let st = strides_along(&vars, &sep, &cards, &mut slot);
            let mut want = vec![f64::NEG_INFINITY; size];
            max_minus_into(&mut want, &up, &belief, &cards, &st, &mut counter);
            let sep_dims: Vec<usize> = sep.iter().map(|&v| cards[v]).collect();
            let belief_st = strides_along(&sep, &vars, &cards, &mut slot);
            let got = minus_permuted(&up, &belief, &sep_dims, &belief_st, &mut counter);
            assert_eq!(got, want, "case {case}");
        }
    }

    /// `add_inputs` against the entry-by-entry definition, on random cluster
    /// shapes and sub-scopes of every size (scalar, contiguous, expanded and
    /// gathered blocks all occur).
    #[test]
    fn blocked_addition_equals_entrywise_addition() {
        let mut rng = SplitMix64::new(5);
        let mut counter = Vec::new();
        for case in 0..400 {
            let d = 1 + rng.below(9);
            let cards: Vec<usize> = (0..d).map(|_| 1 + rng.below(4)).collect();
            let vars: Vec<usize> = (0..d).collect();
            let size: usize = cards.iter().product();
            let mut tables = Vec::new();
            for _ in 0..1 + rng.below(4) {
                let mut sub: Vec<usize> =
                    vars.iter().copied().filter(|_| rng.unit() < 0.5).collect();
                // Scopes are in any order.
                if sub.len() > 1 && rng.unit() < 0.5 {
                    sub.reverse();
                }
                let n: usize = sub.iter().map(|&v| cards[v]).product();
                let vals: Vec<f64> = (0..n).map(|_| rng.unit()).collect();
                tables.push((sub, vals));
            }
            let mut slot = vec![0usize; d];
            let inputs: Vec<(Vec<usize>, &[f64])> = tables
                .iter()
                .map(|(sub, vals)| {
                    (
                        strides_along(&vars, sub, &cards, &mut slot),
                        vals.as_slice(),
                    )
                })
                .collect();
            let mut got = vec![0.5; size];
            add_inputs(&mut got, &cards, &inputs, &mut counter);
            let (built, message) = cluster_table(&cards, &inputs, &mut counter);
            assert_eq!(message, row_maxima(&built, cards[d - 1]), "case {case}");
            for (e, (b, g)) in built.iter().zip(&got).enumerate() {
                assert!(
                    (b + 0.5 - g).abs() < 1e-12,
                    "case {case}, entry {e}: cluster_table {b} vs {g}"
                );
            }
            for (e, g) in got.iter().enumerate() {
                // Digits of entry e, last variable fastest.
                let mut x = vec![0usize; d];
                let mut r = e;
                for j in (0..d).rev() {
                    x[j] = r % cards[j];
                    r /= cards[j];
                }
                let want: f64 = 0.5
                    + tables
                        .iter()
                        .map(|(sub, vals)| vals[sub.iter().fold(0, |a, &v| a * cards[v] + x[v])])
                        .sum::<f64>();
                assert!(
                    (g - want).abs() < 1e-12,
                    "case {case}, entry {e}: {g} vs {want}"
                );
            }
        }
    }
}
