# The nashtrack image, built from nothing: no base image is pulled.
# deploy/build-image.sh assembles the build context: the nashtrack binary
# from the host's cargo build, the exact glibc shared objects it links
# (found with ldd), /etc/nsswitch.conf and empty /tmp and /out.
FROM scratch
COPY . /
ENV RUST_LOG=warn,zenoh=error
WORKDIR /out
ENTRYPOINT ["/nashtrack"]
