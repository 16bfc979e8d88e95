# LiloDriver: `make demo` runs the main job, `make test` runs every test. Both install what they need.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PKGS := $(sort $(wildcard ros2_ws/src/lilo_*/setup.py))
# What the rosidl build of the interfaces reads: a changed .msg rebuilds them (incrementally) into the venv.
INTERFACES := $(sort $(wildcard ros2_ws/src/lilo_msgs/CMakeLists.txt ros2_ws/src/lilo_msgs/package.xml \
	ros2_ws/src/lilo_msgs/msg/*.msg ros2_ws/src/lilo_msgs/srv/*.srv scripts/ros_wheels/tf2_msgs/CMakeLists.txt \
	scripts/ros_wheels/tf2_msgs/package.xml scripts/ros_wheels/tf2_msgs/msg/*.msg))
DEMO_DATA := data/demo

.PHONY: venv demo test colcon clean

# The venv is rebuilt whenever the pins, a package's setup.py, an interface file or an installer changes.
# ROS 2 Jazzy comes from its PyPI wheels (requirements-ros.txt: rclpy, Fast DDS, common_interfaces, the rosidl
# toolchain), and scripts/build_ros_interfaces.sh builds lilo_msgs (and tf2_msgs' messages) with rosidl into
# the venv: `import rclpy, lilo_msgs.msg` works in .venv with nothing sourced (docs/deploy.md, "The pip route").
# llama-cpp-python (in requirements.txt) compiles from source, ~5 min on 2 cores, once per pip cache. Never a
# native build (its AMX kernels crash here): the vector features this CPU has, AMX off; without AVX-512 this is
# the plain -DGGML_NATIVE=OFF build (AVX2/FMA/F16C).
CPU_FLAGS := $(shell grep -m1 '^flags' /proc/cpuinfo 2>/dev/null)
LLAMA_CMAKE_ARGS := -DGGML_NATIVE=OFF \
	$(foreach f,AVX2:avx2 FMA:fma F16C:f16c AVX512:avx512f AVX512_VNNI:avx512_vnni AVX512_VBMI:avx512vbmi \
	AVX512_BF16:avx512_bf16 AVX_VNNI:avx_vnni,$(if $(filter $(word 2,$(subst :, ,$(f))),$(CPU_FLAGS)),\
	-DGGML_$(word 1,$(subst :, ,$(f)))=ON)) -DGGML_AMX_TILE=OFF -DGGML_AMX_INT8=OFF -DGGML_AMX_BF16=OFF

$(VENV)/.stamp: requirements.txt requirements-ros.txt $(PKGS) $(INTERFACES) scripts/install_models.sh \
		scripts/build_ros_interfaces.sh scripts/repoint_ros_cmake.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	CMAKE_ARGS="$(LLAMA_CMAKE_ARGS)" $(PY) -m pip install -q -r requirements.txt -r requirements-ros.txt
	bash scripts/install_models.sh $(PY)
	$(PY) -m pip install -q --no-deps --no-build-isolation $(foreach p,$(PKGS),-e $(dir $(p)))
	bash scripts/build_ros_interfaces.sh $(VENV)
	touch $@

venv: $(VENV)/.stamp

demo: venv
	bash scripts/demo.sh

test: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(PY) -m pytest

clean:
	rm -rf $(VENV) build install log
