# One image for every SIL process of docker-compose.yml (secrets, link emulator, vehicles,
# evaluator, control centre); the Zenoh router runs from the eclipse/zenoh image.
#   docker build --network host -t scc-uav-positioning:latest .
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app

# Dependencies first, from pyproject.toml alone (empty packages stand in for the sources), so
# that editing the code does not reinstall them.
COPY pyproject.toml ./
RUN mkdir -p scc cc uav_sim ue_sim link_emulator \
    && for p in scc cc uav_sim ue_sim link_emulator; do touch $p/__init__.py; done \
    && pip install . && pip uninstall -y scc-uav-positioning && rm -rf scc cc uav_sim ue_sim link_emulator

# The project (the packages listed in pyproject.toml and the scenarios); README* may be absent.
COPY README* ./
COPY scc ./scc
COPY cc ./cc
COPY uav_sim ./uav_sim
COPY ue_sim ./ue_sim
COPY link_emulator ./link_emulator
COPY configs ./configs
RUN pip install --no-deps . && python -c "import zenoh, pymavlink, numpy, scc"

# Compile the models into the image (numba's on-disk cache): containers start without
# compiling, and never a dozen of them at once.
RUN python -m scc.warmup configs/*.yaml

CMD ["scc", "--help"]
