# One image for every SIL process of docker-compose.yml (link emulator, vehicles,
# evaluator, control centre); the Zenoh router runs from the eclipse/zenoh image.
#   docker build -t scc-uav-positioning:latest .
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app

# Only what the package needs (the packages listed in pyproject.toml and the
# scenarios); README* may be absent.
COPY pyproject.toml README* ./
COPY scc ./scc
COPY cc ./cc
COPY uav_sim ./uav_sim
COPY ue_sim ./ue_sim
COPY link_emulator ./link_emulator
COPY configs ./configs

RUN pip install . \
    && python -c "import zenoh, pymavlink, numpy, scc"

# Compile the models into the image (numba's on-disk cache): containers start without
# compiling, and never a dozen of them at once.
RUN python -m scc.warmup configs/*.yaml

CMD ["scc", "--help"]
