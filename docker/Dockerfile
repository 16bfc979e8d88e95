# LiloDriver on ROS 2 Jazzy: the pinned Python dependencies, the colcon-built workspace (lilo_msgs included),
# and scripts/bringup.sh as the entry point (one `ros2 run` process per node). Build from the repository root:
#   docker build -f docker/Dockerfile -t lilodriver .
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1

# Ubuntu 24.04's Python is externally managed (PEP 668), so the pins go into a venv; it sees the system and
# ROS Python packages (rclpy, rosidl's generators) through --system-site-packages and PYTHONPATH.
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3-venv python3-pip ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*
RUN python3 -m venv --system-site-packages /opt/lilo-venv
ENV PATH=/opt/lilo-venv/bin:$PATH

WORKDIR /lilodriver
COPY requirements.txt .
# torch stays pinned exactly; its CPU build comes first, from PyTorch's CPU index (PyPI's wheel pulls CUDA),
# so the requirements then find it satisfied.
RUN pip install --index-url https://download.pytorch.org/whl/cpu "$(grep '^torch==' requirements.txt)" \
    && pip install -r requirements.txt

COPY ros2_ws/src ros2_ws/src
COPY scripts scripts
COPY docs docs
# colcon from the venv, so the node scripts in install/<pkg>/lib/<pkg>/ run with the venv's interpreter.
RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths ros2_ws/src --build-base /tmp/colcon-build --install-base /lilodriver/install \
    && rm -rf /tmp/colcon-build log

COPY docker/entrypoint.sh /usr/local/bin/lilo-entrypoint
RUN chmod +x /usr/local/bin/lilo-entrypoint scripts/*.sh
VOLUME ["/data"]
ENTRYPOINT ["lilo-entrypoint"]
CMD ["--data", "/data", "--split", "val14", "--per-type", "1"]
