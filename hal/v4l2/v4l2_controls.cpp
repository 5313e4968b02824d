// V4L2 controls by v4l2-ctl name: enumeration with VIDIOC_QUERY_EXT_CTRL, range checks, set and read back.
#include "fovea/hal/v4l2/v4l2_controls.hpp"

#include <linux/videodev2.h>

#include <cctype>

#include "v4l2_util.hpp"

namespace fovea::hal::v4l2 {

const char* controlTypeName(std::uint32_t type) {
  switch (type) {
    case V4L2_CTRL_TYPE_INTEGER: return "int";
    case V4L2_CTRL_TYPE_BOOLEAN: return "bool";
    case V4L2_CTRL_TYPE_MENU: return "menu";
    case V4L2_CTRL_TYPE_INTEGER_MENU: return "intmenu";
    case V4L2_CTRL_TYPE_BUTTON: return "button";
    case V4L2_CTRL_TYPE_INTEGER64: return "int64";
    case V4L2_CTRL_TYPE_BITMASK: return "bitmask";
    case V4L2_CTRL_TYPE_STRING: return "string";
    default: return "compound";
  }
}

std::string controlName(std::string_view label) {
  std::string name;
  bool gap = false;
  for (const char c : label) {
    if (std::isalnum(static_cast<unsigned char>(c)) != 0) {
      if (gap && !name.empty()) name += '_';
      name += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      gap = false;
    } else {
      gap = true;
    }
  }
  return name;
}

namespace {

bool isSimpleType(std::uint32_t type) {
  return type == V4L2_CTRL_TYPE_INTEGER || type == V4L2_CTRL_TYPE_BOOLEAN || type == V4L2_CTRL_TYPE_MENU ||
         type == V4L2_CTRL_TYPE_INTEGER_MENU || type == V4L2_CTRL_TYPE_BUTTON || type == V4L2_CTRL_TYPE_INTEGER64 ||
         type == V4L2_CTRL_TYPE_BITMASK;
}

// One control value through the extended API (it carries 64-bit values and works for every control class).
int readValue(int fd, std::uint32_t id, std::int64_t& value) {
  v4l2_ext_control control{};
  control.id = id;
  v4l2_ext_controls controls{};
  controls.which = V4L2_CTRL_WHICH_CUR_VAL;
  controls.count = 1;
  controls.controls = &control;
  if (xioctl(fd, VIDIOC_G_EXT_CTRLS, &controls) != 0) return errno;
  value = control.value64;
  return 0;
}

int writeValue(int fd, const ControlInfo& info, std::int64_t value) {
  v4l2_ext_control control{};
  control.id = info.id;
  if (info.type == V4L2_CTRL_TYPE_INTEGER64) {
    control.value64 = value;
  } else {
    control.value = static_cast<std::int32_t>(value);
  }
  v4l2_ext_controls controls{};
  controls.which = V4L2_CTRL_WHICH_CUR_VAL;
  controls.count = 1;
  controls.controls = &control;
  return xioctl(fd, VIDIOC_S_EXT_CTRLS, &controls) != 0 ? errno : 0;
}

}  // namespace

Expected<std::vector<ControlInfo>> queryControls(int fd) {
  std::vector<ControlInfo> result;
  v4l2_query_ext_ctrl query{};
  query.id = V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND;
  while (xioctl(fd, VIDIOC_QUERY_EXT_CTRL, &query) == 0) {
    const std::uint32_t id = query.id;
    if ((query.flags & V4L2_CTRL_FLAG_DISABLED) == 0 && query.type != V4L2_CTRL_TYPE_CTRL_CLASS &&
        isSimpleType(query.type)) {
      ControlInfo info;
      info.id = id;
      info.label.assign(query.name, strnlen(query.name, sizeof query.name));
      info.name = controlName(info.label);
      info.type = query.type;
      info.minimum = query.minimum;
      info.maximum = query.maximum;
      info.step = static_cast<std::int64_t>(query.step);
      info.default_value = query.default_value;
      info.read_only = (query.flags & V4L2_CTRL_FLAG_READ_ONLY) != 0;
      info.write_only = (query.flags & V4L2_CTRL_FLAG_WRITE_ONLY) != 0 || query.type == V4L2_CTRL_TYPE_BUTTON;
      info.inactive = (query.flags & V4L2_CTRL_FLAG_INACTIVE) != 0;
      if (!info.write_only) {
        const int err = readValue(fd, id, info.value);
        if (err == ENODEV) return ioctlError("VIDIOC_G_EXT_CTRLS", info.label.c_str(), err);
      }
      if (query.type == V4L2_CTRL_TYPE_MENU || query.type == V4L2_CTRL_TYPE_INTEGER_MENU) {
        for (std::int64_t index = query.minimum; index <= query.maximum; ++index) {
          v4l2_querymenu menu{};
          menu.id = id;
          menu.index = static_cast<std::uint32_t>(index);
          if (xioctl(fd, VIDIOC_QUERYMENU, &menu) != 0) continue;  // gaps in a menu are allowed
          if (query.type == V4L2_CTRL_TYPE_MENU) {
            const auto* text = reinterpret_cast<const char*>(menu.name);
            info.menu.emplace_back(index, std::string(text, strnlen(text, sizeof menu.name)));
          } else {
            info.menu.emplace_back(index, std::to_string(menu.value));
          }
        }
      }
      result.push_back(std::move(info));
    }
    query.id = id | V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND;
  }
  if (errno == ENODEV) return ioctlError("VIDIOC_QUERY_EXT_CTRL", "control list", errno);
  return result;
}

const ControlInfo* findControl(const std::vector<ControlInfo>& controls, std::string_view name) {
  const std::string wanted = controlName(name);
  for (const auto& control : controls) {
    if (control.name == wanted) return &control;
  }
  return nullptr;
}

namespace {

std::unexpected<Error> unknownControl(const std::vector<ControlInfo>& controls, std::string_view name) {
  std::string known;
  for (const auto& control : controls) {
    if (known.size() > 150) {
      known += ", ...";
      break;
    }
    known += (known.empty() ? "" : ", ") + control.name;
  }
  return std::unexpected(makeError(Errc::kNotFound, "the camera has no control of that name", "'%.*s'; it has: %s",
                                   static_cast<int>(name.size()), name.data(), known.c_str()));
}

}  // namespace

Expected<std::int64_t> getControl(int fd, const std::vector<ControlInfo>& controls, std::string_view name) {
  const ControlInfo* info = findControl(controls, name);
  if (info == nullptr) return unknownControl(controls, name);
  if (info->write_only) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "control cannot be read", "%s", info->name.c_str()));
  }
  std::int64_t value = 0;
  if (const int err = readValue(fd, info->id, value); err != 0) {
    return ioctlError("VIDIOC_G_EXT_CTRLS", info->name.c_str(), err);
  }
  return value;
}

Expected<std::int64_t> setControl(int fd, const std::vector<ControlInfo>& controls, const ControlSetting& setting) {
  const ControlInfo* info = findControl(controls, setting.name);
  if (info == nullptr) return unknownControl(controls, setting.name);
  const auto value = static_cast<long long>(setting.value);
  if (info->read_only) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "control is read-only", "%s", info->name.c_str()));
  }
  if (info->type != V4L2_CTRL_TYPE_BUTTON) {
    if (setting.value < info->minimum || setting.value > info->maximum) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "control value out of range", "%s = %lld, range [%lld, %lld]",
                                       info->name.c_str(), value, static_cast<long long>(info->minimum),
                                       static_cast<long long>(info->maximum)));
    }
    if (info->type == V4L2_CTRL_TYPE_INTEGER && info->step > 1 && (setting.value - info->minimum) % info->step != 0) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "control value is not on the control's step",
                                       "%s = %lld, min %lld step %lld", info->name.c_str(), value,
                                       static_cast<long long>(info->minimum), static_cast<long long>(info->step)));
    }
    if (info->type == V4L2_CTRL_TYPE_MENU || info->type == V4L2_CTRL_TYPE_INTEGER_MENU) {
      bool listed = false;
      std::string entries;
      for (const auto& [index, label] : info->menu) {
        listed = listed || index == setting.value;
        entries += (entries.empty() ? "" : ", ") + std::to_string(index) + "=" + label;
      }
      if (!listed) {
        return std::unexpected(makeError(Errc::kInvalidConfig, "control value is not one of its menu entries",
                                         "%s = %lld; entries: %s", info->name.c_str(), value, entries.c_str()));
      }
    }
  }
  if (const int err = writeValue(fd, *info, setting.value); err != 0) {
    if (err == EACCES) {
      return std::unexpected(makeError(Errc::kIo, "control is inactive now (e.g. manual exposure while auto "
                                       "exposure is on: set the auto control first)", "%s", info->name.c_str()));
    }
    return ioctlError("VIDIOC_S_EXT_CTRLS", info->name.c_str(), err);
  }
  if (info->write_only) return setting.value;
  std::int64_t read_back = 0;
  if (const int err = readValue(fd, info->id, read_back); err != 0) {
    return ioctlError("VIDIOC_G_EXT_CTRLS", info->name.c_str(), err);
  }
  return read_back;
}

}  // namespace fovea::hal::v4l2
