# The image every cluster node and scheduled job runs: the robosaber package on the Ray base image.
# Build from the repository root:  docker build -f infra/docker/Dockerfile -t robosaber:latest .
# GPU nodes: build with --build-arg BASE=rayproject/ray:2.61.0-py311-gpu and TORCH_INDEX set to the
# CUDA wheel index; the CPU image installs the CPU build of torch.
ARG BASE=rayproject/ray:2.61.0-py311
FROM ${BASE}
ARG TORCH_SPEC="torch==2.13.0"
ARG TORCH_INDEX="https://download.pytorch.org/whl/cpu"
USER root
WORKDIR /opt/robosaber
COPY pyproject.toml README.md ./
COPY robosaber ./robosaber
COPY pipeline ./pipeline
COPY stages ./stages
COPY schemas ./schemas
COPY models ./models
# torch first from the chosen index, so the package's pin is already satisfied
RUN pip install --no-cache-dir --index-url ${TORCH_INDEX} "${TORCH_SPEC}" \
 && pip install --no-cache-dir ".[test]" \
 && robosaber --help > /dev/null
ENV ROBOSABER_LAKE=/data/lake
USER ray
ENTRYPOINT ["robosaber"]
CMD ["--help"]
