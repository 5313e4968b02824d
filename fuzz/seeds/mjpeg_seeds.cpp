// Writes the mjpeg fuzz target's seeds (fuzz/corpus/mjpeg/): small baseline JPEGs in each subsampling a UVC
// camera sends, a progressive one (refused by the decoder), and a truncated one. Run by fuzz/seeds/make_seeds.
#include <turbojpeg.h>

#include <cstdio>
#include <string>
#include <vector>

namespace {
bool write(const std::string& path, const unsigned char* data, unsigned long size) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return false;
  std::fwrite(data, 1, size, f);
  return std::fclose(f) == 0;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: mjpeg_seeds OUT_DIR\n");
    return 2;
  }
  const std::string dir = argv[1];
  struct Seed {
    const char* name;
    int w, h, subsampling, flags;
    unsigned long keep;  // bytes kept (0: all): a truncated frame
  };
  const Seed seeds[] = {
      {"422-32x16.jpg", 32, 16, TJSAMP_422, 0, 0},   {"420-24x24.jpg", 24, 24, TJSAMP_420, 0, 0},
      {"444-8x8.jpg", 8, 8, TJSAMP_444, 0, 0},       {"gray-16x8.jpg", 16, 8, TJSAMP_GRAY, 0, 0},
      {"progressive-16x16.jpg", 16, 16, TJSAMP_420, TJFLAG_PROGRESSIVE, 0},
      {"truncated-32x16.jpg", 32, 16, TJSAMP_422, 0, 200},
  };
  tjhandle tj = tjInitCompress();
  for (const Seed& s : seeds) {
    std::vector<unsigned char> bgr(static_cast<std::size_t>(s.w * s.h * 3));
    for (int y = 0; y < s.h; ++y)
      for (int x = 0; x < s.w; ++x)
        for (int c = 0; c < 3; ++c) bgr[static_cast<std::size_t>((y * s.w + x) * 3 + c)] = static_cast<unsigned char>(x * 8 + y * 4 + c * 60);
    unsigned char* out = nullptr;
    unsigned long size = 0;
    if (tjCompress2(tj, bgr.data(), s.w, 0, s.h, TJPF_BGR, &out, &size, s.subsampling, 75, s.flags) != 0) {
      std::fprintf(stderr, "%s: %s\n", s.name, tjGetErrorStr2(tj));
      return 1;
    }
    if (!write(dir + "/" + s.name, out, s.keep > 0 && s.keep < size ? s.keep : size)) return 1;
    tjFree(out);
  }
  tjDestroy(tj);
  return 0;
}
