# find_package(OpenCV REQUIRED COMPONENTS core imgproc videoio imgcodecs) for the small Debian
# packages. OpenCV's own OpenCVConfig.cmake ships only in Debian's libopencv-dev, which pulls in
# every OpenCV module (viz with VTK, dnn, ...); the per-module packages momp installs
# (libopencv-{core,imgproc,videoio,imgcodecs}-dev) hold the headers and libraries but no CMake
# config. So: OpenCV's config when there is one, else each requested module's header and library
# found directly. Sets OpenCV_FOUND, OpenCV_VERSION, OpenCV_INCLUDE_DIRS, OpenCV_LIBS (imported
# targets opencv_<module>, as OpenCV's config names them).
find_package(OpenCV CONFIG QUIET COMPONENTS ${OpenCV_FIND_COMPONENTS})
if(OpenCV_FOUND)
  set(OpenCV_FIND_DETAILS "OpenCV's CMake config ${OpenCV_DIR}")
else()
  find_path(OpenCV_INCLUDE_DIR opencv2/core/version.hpp PATH_SUFFIXES opencv4)
  set(OpenCV_VERSION "")
  if(OpenCV_INCLUDE_DIR)
    file(STRINGS ${OpenCV_INCLUDE_DIR}/opencv2/core/version.hpp version_lines
         REGEX "^#define CV_VERSION_(MAJOR|MINOR|REVISION) +[0-9]+")
    foreach(part MAJOR MINOR REVISION)
      string(REGEX REPLACE ".*CV_VERSION_${part} +([0-9]+).*" "\\1" OpenCV_VERSION_${part}
                           "${version_lines}")
    endforeach()
    set(OpenCV_VERSION "${OpenCV_VERSION_MAJOR}.${OpenCV_VERSION_MINOR}.${OpenCV_VERSION_REVISION}")
  endif()
  set(OpenCV_LIBS "")
  set(required_vars OpenCV_INCLUDE_DIR)
  foreach(module ${OpenCV_FIND_COMPONENTS})
    find_library(OpenCV_${module}_LIBRARY opencv_${module})
    if(NOT EXISTS ${OpenCV_INCLUDE_DIR}/opencv2/${module}.hpp)
      set(OpenCV_${module}_LIBRARY OpenCV_${module}_LIBRARY-NOTFOUND)
    endif()
    list(APPEND required_vars OpenCV_${module}_LIBRARY)
    if(OpenCV_${module}_LIBRARY AND NOT TARGET opencv_${module})
      add_library(opencv_${module} UNKNOWN IMPORTED)
      set_target_properties(opencv_${module} PROPERTIES IMPORTED_LOCATION ${OpenCV_${module}_LIBRARY}
                            INTERFACE_INCLUDE_DIRECTORIES ${OpenCV_INCLUDE_DIR})
    endif()
    list(APPEND OpenCV_LIBS opencv_${module})
  endforeach()
  set(OpenCV_INCLUDE_DIRS ${OpenCV_INCLUDE_DIR})
  set(OpenCV_FIND_DETAILS "headers ${OpenCV_INCLUDE_DIR}")
  include(FindPackageHandleStandardArgs)
  find_package_handle_standard_args(OpenCV REQUIRED_VARS ${required_vars} VERSION_VAR OpenCV_VERSION
    REASON_FAILURE_MESSAGE "install the Debian packages libopencv-imgproc-dev libopencv-videoio-dev libopencv-imgcodecs-dev (.ci/install-deps)")
endif()
