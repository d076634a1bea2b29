# Source on the GPU machine, from the project root, in each of the calls that carry a part of the prebuilt
# CUDA kernels (scripts/prebuild_cuda_kernels.py: .cache/cuda-kernels/k<i>/, one per call, beside the device
# wheels' pieces). Parks the part carried in /tmp/kparts; once all parts are there, unpacks the kernels into
# $WARP_CACHE_PATH (default /tmp/wc), where Warp's CUDA loads find them instead of compiling. Never fails the
# command: without the kernels Warp compiles them as before.
_kp=/tmp/kparts; mkdir -p "$_kp"
for _p in .cache/cuda-kernels/k*/kernels.part*; do
  [ -f "$_p" ] && cp "$_p" "$_kp/" && cp "$(dirname "$_p")/count" "$_kp/count"
done
_wc=${WARP_CACHE_PATH:-/tmp/wc}
if [ ! -f "$_wc/.prebuilt" ] && [ -f "$_kp/count" ]; then
  _n=$(cat "$_kp/count"); _list=""; _all=1
  for _i in $(seq 1 "$_n"); do [ -f "$_kp/kernels.part$_i" ] || _all=0; _list="$_list $_kp/kernels.part$_i"; done
  if [ "$_all" = 1 ]; then
    mkdir -p "$_wc" && cat $_list | tar -xz -C "$_wc" && touch "$_wc/.prebuilt" \
      && echo "prebuilt CUDA kernels unpacked into $_wc: $(find "$_wc" -name '*.cubin' | wc -l) binaries"
  else
    echo "prebuilt kernel parts parked so far: $(ls "$_kp" | grep -c part) of $_n"
  fi
fi
true
