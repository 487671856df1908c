"""Camera streams of the SITL: RTP/H.264 through ffmpeg (PX4 convention) and JPEG / true depth over UDP.

The receivers live in the plugin: :class:`gcs_plugin.video.FrameSource` reads both, through
:mod:`gcs_plugin.capture` (RTP) and :mod:`gcs_plugin.jpeg_udp_receiver`; ``uav-oa bench stream``
(:mod:`uav_oa.bench_stream`) measures both transports.
"""

from sim.stream.errors import StreamError
from sim.stream.jpeg_udp import DepthUdpSender, JpegUdpSender, parse_frame_url
from sim.stream.rtp import DEFAULT_RTP_PORT, RtpH264Streamer

__all__ = ["DEFAULT_RTP_PORT", "DepthUdpSender", "JpegUdpSender", "RtpH264Streamer", "StreamError", "parse_frame_url"]
