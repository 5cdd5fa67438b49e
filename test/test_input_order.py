"""The switcher's lock-step input order: arrival order across topics never changes what is
handled when (rsr_ros.runtime.input_order)."""
import random

from rsr_ros.runtime.input_order import InputOrder

MS = 1_000_000


def mark(n, sent, hold=False, belief=False, t=None):
    """A mark at t ns (default: the last reading's stamp)."""
    t = max(sent['pose'] - 1, 0) if t is None else t
    return {'node': 'sim_node', 'mark': n, 'time': t * 1e-9, 'hold': hold, 'belief': belief,
            'for': ['switcher_node'] if hold else [], **sent}


def publications(steps=40):
    """A simulator's output stream: per step (20 ms) a reading pair every third step, an
    observation at step 10 and 30 (a hold), a navigation event at 20 (a hold), a belief
    re-publication due after the readings of steps 15 and 27, a sighting belief at the hold
    of step 30, a hold after the last reading.  Segments end at holds; items are (topic,
    payload)."""
    sent = {'pose': 0, 'battery': 0, 'observation': 0, 'navigation': 0}
    segments, seg, n, seq = [], [], 0, 1
    for step in range(1, steps + 1):
        t = step * 20 * MS
        if step in (10, 30):
            sent['observation'] += 1
            seg.append(('observation', ('observation', t, f'obs{step}')))
            n += 1
            seg.append(('lock_step', mark(n, sent, hold=True, t=t)))
            if step == 30:      # a sighting: its belief comes at this hold
                seq += 1
                seg.append(('after_hold', seq))
            segments.append(seg)
            seg = []
        if step == 20:
            sent['navigation'] += 1
            seg.append(('navigation', ('navigation', t, 'nav20')))
            n += 1
            seg.append(('lock_step', mark(n, sent, hold=True, t=t)))
            segments.append(seg)
            seg = []
        if step % 3 == 0:
            sent['pose'] = sent['battery'] = t + 1
            seg.append(('pose', ('pose', t, f'pose{step}')))
            seg.append(('battery', ('battery', t, f'battery{step}')))
            if step in (15, 27):
                n += 1
                seq += 1
                seg.append(('lock_step', mark(n, sent, belief=True)))
                seg.append(('due', (n, seq)))
    seg.append(('lock_step', mark(n + 1, sent, hold=True)))     # the last reading's hold
    segments.append(seg)
    return segments


def expected(segments):
    out = []
    for seg in segments:
        for topic, item in seg:
            if topic in ('pose', 'battery', 'observation', 'navigation'):
                out.append(item[2])
            elif topic == 'due':
                out.append(f'belief{item[1]}')
            elif topic == 'after_hold':
                out.append(f'belief{item}')
    return out


def deliver(segments, rng, resend=False):
    """Feed each segment in a random interleaving that keeps every topic's own order
    (belief_node answers a due mark on two topics of its own, at any later point); a hold
    releases the next segment only once the order has handled its mark."""
    order, handled = InputOrder(), []
    order.schedule(0.29, 0.24)          # due at the readings of steps 15 and 27
    order.published(0, 1)
    order.add_belief(1, 'belief1')

    def drain():
        while (item := order.pop()) is not None:
            if item[0] == 'input':
                handled.append(item[3])
            elif item[0] == 'belief':
                handled.append(item[2])
    for seg in segments:
        streams: dict = {}
        for topic, item in seg:
            if topic == 'due':
                mark_n, seq = item
                streams.setdefault('belief', []).append(('belief', seq))
                streams.setdefault('bn_ack', []).append(('bn_ack', (mark_n, seq)))
            elif topic != 'after_hold':
                streams.setdefault(topic, []).append((topic, item))
        pending = {k: list(v) for k, v in streams.items()}
        while any(pending.values()):
            topic = rng.choice([k for k, v in pending.items() if v])
            kind, item = pending[topic].pop(0)
            if kind in ('pose', 'battery', 'observation', 'navigation'):
                order.add(kind, item[1], item[2])
                if resend and kind == 'pose':
                    assert not order.add(kind, item[1], item[2])     # re-sent: dropped
            elif kind == 'lock_step':
                order.add_mark(item)
            elif kind == 'belief':
                order.add_belief(item, f'belief{item}')
            else:
                order.published(*item)
            drain()
        for topic, item in seg:
            if topic == 'after_hold':       # belief_node answers the switcher's ack
                order.published(order.at_mark, item)
                order.add_belief(item, f'belief{item}')
                drain()
    drain()
    return handled


def test_every_arrival_order_handles_the_publication_order():
    segments = publications()
    want = ['belief1'] + expected(segments)
    for seed in range(200):
        assert deliver(segments, random.Random(seed), resend=seed % 2 == 0) == want, seed


def test_the_start_waits_for_belief_node_and_its_first_belief():
    order = InputOrder()
    order.add('pose', 20 * MS, 'p0')
    order.add('battery', 20 * MS, 'b0')
    order.add('pose', 60 * MS, 'p1')
    assert order.pop() is None                      # nothing from belief_node yet
    order.add_belief(1, 'belief1')
    assert order.pop() is None                      # ... nor its acknowledgement
    order.published(0, 1)
    order.schedule(None, None)
    assert [order.pop()[2], order.pop()[3], order.pop()[3]] == ['belief1', 'p0', 'b0']


def started(at=None, period=None) -> InputOrder:
    """An order past its start: belief_node's schedule known, its first belief consumed."""
    order = InputOrder()
    order.schedule(at, period)
    order.published(0, 1)
    order.add_belief(1, 'belief1')
    assert order.pop() == ('belief', 1, 'belief1')
    return order


def test_an_observation_waits_for_its_mark_and_readings_for_their_partner():
    order = started()
    order.add('pose', 20 * MS, 'p0')
    order.add('battery', 20 * MS, 'b0')
    assert order.pop()[3] == 'p0'
    assert order.pop() is None                      # b0 last? the next pose may be earlier
    order.add('pose', 60 * MS, 'p1')
    assert order.pop()[3] == 'b0'
    assert order.pop() is None                      # the battery reading may come first
    order.add('observation', 80 * MS, 'o1')
    order.add('battery', 60 * MS, 'b1')
    assert order.pop()[3] == 'p1'
    assert order.pop() is None                      # the observation's mark is not here
    order.add_mark(mark(1, {'pose': 60 * MS + 1, 'battery': 60 * MS + 1, 'observation': 1,
                            'navigation': 0}, hold=True))
    assert [order.pop()[3], order.pop()[3]] == ['b1', 'o1']
    assert order.pop()[0] == 'mark' and order.at_mark == 1
    assert order.now_ns == 80 * MS


def test_a_due_belief_holds_everything_after_its_mark():
    order = started(0.05, 1.0)
    sent = {'pose': 60 * MS + 1, 'battery': 60 * MS + 1, 'observation': 0, 'navigation': 0}
    order.add_mark(mark(1, sent, belief=True))
    for t in (60, 120):
        order.add('pose', t * MS, f'p{t}')
        order.add('battery', t * MS, f'b{t}')
    got = [order.pop()[3], order.pop()[3], order.pop()[0]]
    assert got == ['p60', 'b60', 'mark']
    assert order.pop() is None                      # belief_node has not answered yet
    order.add_belief(2, 'belief2')
    assert order.pop() is None                      # ... nor said where it belongs
    order.published(1, 2)
    assert order.pop() == ('belief', 2, 'belief2')
    assert order.pop()[3] == 'p120'
    assert not order.add_belief(2, 'again')         # a re-sent belief is dropped
