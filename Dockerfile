# One image for the service (`abhsmc serve`) and the simulated robot (`abhsmc robot`).
# Used by docker-compose.yml; nothing is fetched at run time.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache

WORKDIR /app
# Dependencies first, so that code changes do not re-install them; pinned like every install
# (constraints.txt, refreshed by scripts/dev.sh lock); the core with the parts the image runs: the service,
# the robot process and the ROS 2 interop (not the Dask cluster).
COPY pyproject.toml README.md constraints.txt ./
COPY abhsmc/__init__.py abhsmc/__init__.py
RUN pip install --no-cache-dir -c constraints.txt ".[service,robot,ros]" && pip uninstall -y abhsmc

COPY abhsmc abhsmc
COPY protocol protocol
COPY zenohsec zenohsec
COPY interop interop
COPY common common
COPY sim sim
COPY nav nav
COPY study study
COPY robot robot
COPY controller controller
COPY planner planner
COPY firmware firmware
COPY pil pil
COPY backend backend
COPY frontend frontend
COPY examples examples
# Editable, so the service finds frontend/ and the robot finds examples/ beside the packages.
RUN pip install --no-cache-dir --no-deps -e .

RUN useradd --create-home --uid 1000 abhsmc && mkdir -p /data && chown abhsmc /data
USER abhsmc
VOLUME ["/data"]
EXPOSE 8000
CMD ["abhsmc", "--help"]
