"""Offline replay: re-run the downstream part of the pipeline from a recorded stream (pure).

No DDS: the blocks are read from the bag's MCAP by the ``mcap`` library
(:func:`msg_tools.bag_read.read_bag`), decoded as numpy views (:mod:`msg_tools.cdr`), fed to the
same stages the nodes run (:class:`suspension_fatigue.pipeline.OfflinePipeline`), in the same
blocks as they were published — so, with unchanged parameters, the damage equals the live
run's exactly. With other parameters (another mounting location, other mounts) it re-analyses
the recorded body motion: the key use case.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator, Optional, Sequence

from msg_tools.bag_read import read_bag
from msg_tools.blocks import Block, from_block
from msg_tools.cdr import decode_float64_multi_array
from msg_tools.errors import BlockError, InputFileError

from .pipeline import TOPIC_OF, OfflinePipeline, PipelineResult

__all__ = ['recorded_params', 'bag_blocks', 'replay_bag']


def recorded_params(bag, overrides: Sequence[str] = (), params_path: Optional[str] = None):
    """The parameters a bag was recorded with (``BAG/params.yaml``), or ``params_path``.

    A bag without ``params.yaml`` (one not written by ``run``, or recovered without it) is
    refused unless ``params_path`` is given: analysing it with the defaults would silently
    change e.g. the mounting location.
    """
    from .config import load_pipeline_params
    bag = Path(bag)
    if not bag.exists():
        raise InputFileError(bag, 'no such bag (a directory written by `run`, or an .mcap file)')
    if params_path is None:
        candidate = bag / 'params.yaml' if bag.is_dir() else bag.parent / 'params.yaml'
        if not candidate.exists():
            raise InputFileError(bag, 'has no params.yaml (the parameters of the run); give '
                                 '--params P.yaml')
        params_path = str(candidate)
    return load_pipeline_params(params_path, overrides)


def bag_blocks(bag, topic: str, expected_channels=None) -> Iterator[Block]:
    """The blocks recorded on ``topic`` in recorded order.

    Each message's raw CDR (``read_bag``) is decoded as a view of its float64 data and copied
    once into the block's aligned, writable samples (:func:`from_block`, which also checks it).

    Raises
    ------
    InputFileError
        If the bag has no messages on ``topic`` (or is not a readable bag).
    BlockError
        If a message is not a valid signal block.
    """
    found = False
    for msg in read_bag(bag, topics=[topic]):
        found = True
        yield from_block(decode_float64_multi_array(msg.data), expected_channels)
    if not found:
        raise InputFileError(bag, f'no messages on {topic}')


def replay_bag(bag, params, start: str = 'body_motion', keep=(), progress=None,
               stress_model=None) -> PipelineResult:
    """Replay ``bag`` from ``start`` through the downstream stages with ``params``.

    A malformed block (e.g. a bag corrupted inside an uncompressed chunk, whose garbage
    decodes until a block check stops it) is an InputFileError naming the bag and the topic,
    and the message (1 = the topic's first) when the block check on reading stops it.
    """
    pipeline = OfflinePipeline(params, start=start, keep=keep, stress_model=stress_model)
    topic = TOPIC_OF[start]
    read = [0]

    def blocks():
        it = bag_blocks(bag, topic)
        while True:
            try:
                block = next(it)
            except StopIteration:
                return
            except BlockError as exc:
                raise InputFileError(bag, f'{topic} message {read[0] + 1}: {exc}') from None
            read[0] += 1
            yield block
    try:
        return pipeline.run(blocks(), progress=progress)
    except BlockError as exc:       # a stage's own check (time step, overlap)
        raise InputFileError(bag, f'replaying {topic}: {exc}') from None


# --- IMU input: a sensor_msgs/Imu topic of any bag, or a logger CSV (docs/imu.md) -------------

#: IMU samples fed to the stage per call (any split gives the same stream).
IMU_CHUNK = 1024


def imu_params(params_path: Optional[str] = None, overrides: Sequence[str] = ()):
    """The parameters of an IMU replay: ``params_path`` (default: the packaged params file,
    the thesis scenario) with ``overrides``; the ``imu_motion`` section sets the IMU's pose.
    """
    from .config import load_pipeline_params
    if params_path is not None and not Path(params_path).exists():
        raise InputFileError(params_path, 'no such params file')
    return load_pipeline_params(params_path, overrides)


def read_imu_bag(bag, topic: str) -> dict:
    """The sensor_msgs/Imu messages on ``topic`` of a rosbag2 (MCAP or SQLite3) or ROS 1 bag,
    read with ``rosbags.highlevel.AnyReader``, as arrays (:func:`suspension_sim.imu.
    imu_message_rows`), in the bag's order (log time).

    Raises
    ------
    InputFileError
        Not a readable bag, no such topic (the message lists the bag's topics), or a topic of
        another type.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from suspension_sim.imu import imu_message_rows
    path = Path(bag)
    if not path.exists():
        raise InputFileError(path, 'no such bag')
    want = topic if topic.startswith('/') else '/' + topic
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.LATEST)) as reader:
            conns = [c for c in reader.connections if c.topic == want]
            if not conns:
                topics = sorted({c.topic for c in reader.connections})
                raise InputFileError(path, f'no topic {want} (topics: {", ".join(topics)})')
            types = {c.msgtype for c in conns}
            if types - {'sensor_msgs/msg/Imu'}:
                raise InputFileError(path, f'{want} is {", ".join(sorted(types))}, expected '
                                     'sensor_msgs/msg/Imu')
            msgs = [reader.deserialize(raw, c.msgtype)
                    for c, _, raw in reader.messages(connections=conns)]
    except InputFileError:
        raise
    except Exception as exc:        # rosbags' own errors: unreadable, foreign, corrupt
        raise InputFileError(path, f'cannot read the bag with rosbags: {type(exc).__name__}: '
                             f'{exc}') from None
    if not msgs:
        raise InputFileError(path, f'no messages on {want}')
    return imu_message_rows(msgs)


def imu_stage(params):
    """The :class:`~suspension_sim.imu.ImuMotionStage` of ``params`` (its reference point: the
    component CG of the ``mount_force`` section unless ``imu_motion.reference_point`` is set).
    """
    from suspension_sim.component import component_params_from_dict
    from suspension_sim.imu import ImuMotionStage
    cg = component_params_from_dict(params['mount_force'], params['vehicle_sim']).cg
    return ImuMotionStage(params['imu_motion'], component_cg=cg)


def imu_body_motion(stage, samples: dict) -> Iterator[Block]:
    """The body-motion blocks of IMU ``samples`` (``read_imu_bag`` or ``read_imu_csv``
    arrays), fed to ``stage`` in chunks of :data:`IMU_CHUNK`, the last partial block flushed.
    """
    stamped = 'stamp_ns' in samples
    n = len(samples['stamp_ns'] if stamped else samples['t'])
    for i in range(0, n, IMU_CHUNK):
        s = slice(i, i + IMU_CHUNK)
        if stamped:
            yield from stage.process_stamped(samples['stamp_ns'][s], samples['f'][s],
                                             samples['w'][s], samples['q'][s],
                                             samples['q_valid'][s])
        else:
            yield from stage.process(samples['t'][s], samples['f'][s], samples['w'][s])
    yield from stage.flush()


def replay_imu(params, bag=None, topic: Optional[str] = None, csv=None, keep=(),
               progress=None):
    """Mount forces, stress and damage from IMU data: a bag's sensor_msgs/Imu ``topic`` or an
    IMU ``csv``, through :class:`~suspension_sim.imu.ImuMotionStage` (the node's code) and
    the downstream stages from body motion.

    Returns
    -------
    (PipelineResult, dict)
        The result (summary as any replay) and the IMU stage's report (rate, filter, gaps,
        dropped samples, bias).
    """
    from suspension_sim.imu import read_imu_csv
    if (bag is None) == (csv is None):
        raise InputFileError(bag or csv or '-', 'give a bag with an IMU topic or an IMU CSV')
    source = csv if csv is not None else bag
    samples = read_imu_csv(csv) if csv is not None else read_imu_bag(bag, topic)
    stage = imu_stage(params)
    pipeline = OfflinePipeline(params, start='body_motion', keep=keep)
    try:
        result = pipeline.run(imu_body_motion(stage, samples), progress=progress)
    except BlockError as exc:
        raise InputFileError(source, f'replaying the IMU stream: {exc}') from None
    report = stage.report()
    result.summary.setdefault('stream', {})['imu'] = report
    return result, report
