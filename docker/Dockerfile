# Debian 13 ("trixie") image with Debian's own FEniCSx packages and this project.
# The package list is docker/packages.txt, the same manifest run/env installs.
#
#   podman build -f docker/Dockerfile -t porous-pf .      (or docker build ...)
#   podman run --rm porous-pf                             (default scene, 2 ranks)
#   podman run --rm -v $PWD/out:/out porous-pf python -m solver run gas-liquid --output /out/gl
#
# No registry reachable? Import a base image first (see docs/container.md, or run/build-image):
#   debootstrap --variant=minbase trixie ROOT && tar -C ROOT -c . | podman import - debian:trixie-slim
ARG BASE=debian:trixie-slim
FROM ${BASE}

COPY docker/packages.txt /tmp/packages.txt
RUN apt-get update \
 && sed -e 's/#.*//' -e 's/[[:space:]]//g' /tmp/packages.txt | grep -v '^$' \
    | xargs apt-get install -y --no-install-recommends \
 && apt-get clean && rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*.deb /tmp/packages.txt

ENV OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_btl=self,sm \
    OMPI_MCA_rmaps_base_oversubscribe=1 PRTE_MCA_rmaps_default_mapping_policy=:oversubscribe OMPI_MCA_mpi_yield_when_idle=1 \
    PYTHONDONTWRITEBYTECODE=1 XDG_CACHE_HOME=/var/cache/porous-pf-jit

WORKDIR /opt/porous-pf
COPY pyproject.toml README.md ./
COPY solver ./solver
COPY forms ./forms
COPY analysis ./analysis
COPY run ./run
COPY tests ./tests
WORKDIR /out
ENV PYTHONPATH=/opt/porous-pf
CMD ["mpirun", "-n", "2", "python", "-m", "solver", "run", "--output", "/out/default"]
