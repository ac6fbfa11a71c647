#pragma once
// Our own OpenGL 3.3 core function loader: exactly the GL functions Acus draws with, as function
// pointers in acus::render::gl, filled by load_gl() from the current context's get-proc function
// (OSMesa or GLFW). No OpenGL library is linked: linking libGL (GLVND) next to OSMesa binds gl* to
// the wrong implementation. Call them as gl::Clear(...), gl::DrawArrays(...), etc.
//
// Never include this header in a translation unit that includes imgui_impl_opengl3_loader.h:
// that header #defines gl* names as macros and brings its own copy of the GL types.

#include <GL/glcorearb.h>

#include <string>

// X-macro list: X(pointer type, name without the "gl" prefix). Add a function here before using
// it; load_gl() reports every one the context does not provide.
#define ACUS_GL_FUNCTIONS(X)                                    \
  /* state */                                                   \
  X(PFNGLGETSTRINGPROC, GetString)                              \
  X(PFNGLFINISHPROC, Finish)                                    \
  X(PFNGLGETINTEGERVPROC, GetIntegerv)                          \
  X(PFNGLENABLEPROC, Enable)                                    \
  X(PFNGLDISABLEPROC, Disable)                                  \
  X(PFNGLVIEWPORTPROC, Viewport)                                \
  X(PFNGLCLEARCOLORPROC, ClearColor)                            \
  X(PFNGLCLEARDEPTHPROC, ClearDepth)                            \
  X(PFNGLCLEARPROC, Clear)                                      \
  X(PFNGLDEPTHFUNCPROC, DepthFunc)                              \
  X(PFNGLDEPTHMASKPROC, DepthMask)                              \
  X(PFNGLCULLFACEPROC, CullFace)                                \
  X(PFNGLBLENDFUNCSEPARATEPROC, BlendFuncSeparate)              \
  /* shaders */                                                 \
  X(PFNGLCREATESHADERPROC, CreateShader)                        \
  X(PFNGLSHADERSOURCEPROC, ShaderSource)                        \
  X(PFNGLCOMPILESHADERPROC, CompileShader)                      \
  X(PFNGLGETSHADERIVPROC, GetShaderiv)                          \
  X(PFNGLGETSHADERINFOLOGPROC, GetShaderInfoLog)                \
  X(PFNGLDELETESHADERPROC, DeleteShader)                        \
  X(PFNGLCREATEPROGRAMPROC, CreateProgram)                      \
  X(PFNGLATTACHSHADERPROC, AttachShader)                        \
  X(PFNGLLINKPROGRAMPROC, LinkProgram)                          \
  X(PFNGLGETPROGRAMIVPROC, GetProgramiv)                        \
  X(PFNGLGETPROGRAMINFOLOGPROC, GetProgramInfoLog)              \
  X(PFNGLDELETEPROGRAMPROC, DeleteProgram)                      \
  X(PFNGLUSEPROGRAMPROC, UseProgram)                            \
  X(PFNGLGETUNIFORMLOCATIONPROC, GetUniformLocation)            \
  X(PFNGLUNIFORM1FPROC, Uniform1f)                              \
  X(PFNGLUNIFORM3FVPROC, Uniform3fv)                            \
  X(PFNGLUNIFORM4FVPROC, Uniform4fv)                            \
  X(PFNGLUNIFORMMATRIX4FVPROC, UniformMatrix4fv)                \
  /* buffers and vertex arrays */                               \
  X(PFNGLGENVERTEXARRAYSPROC, GenVertexArrays)                  \
  X(PFNGLBINDVERTEXARRAYPROC, BindVertexArray)                  \
  X(PFNGLDELETEVERTEXARRAYSPROC, DeleteVertexArrays)            \
  X(PFNGLGENBUFFERSPROC, GenBuffers)                            \
  X(PFNGLBINDBUFFERPROC, BindBuffer)                            \
  X(PFNGLBUFFERDATAPROC, BufferData)                            \
  X(PFNGLDELETEBUFFERSPROC, DeleteBuffers)                      \
  X(PFNGLVERTEXATTRIBPOINTERPROC, VertexAttribPointer)          \
  X(PFNGLENABLEVERTEXATTRIBARRAYPROC, EnableVertexAttribArray)  \
  X(PFNGLDRAWARRAYSPROC, DrawArrays)                            \
  X(PFNGLDRAWELEMENTSPROC, DrawElements)                        \
  /* framebuffers (multisampled 3D view, resolved by a blit) */ \
  X(PFNGLGENFRAMEBUFFERSPROC, GenFramebuffers)                  \
  X(PFNGLBINDFRAMEBUFFERPROC, BindFramebuffer)                  \
  X(PFNGLDELETEFRAMEBUFFERSPROC, DeleteFramebuffers)            \
  X(PFNGLFRAMEBUFFERRENDERBUFFERPROC, FramebufferRenderbuffer)  \
  X(PFNGLCHECKFRAMEBUFFERSTATUSPROC, CheckFramebufferStatus)    \
  X(PFNGLBLITFRAMEBUFFERPROC, BlitFramebuffer)                  \
  X(PFNGLGENRENDERBUFFERSPROC, GenRenderbuffers)                \
  X(PFNGLBINDRENDERBUFFERPROC, BindRenderbuffer)                \
  X(PFNGLDELETERENDERBUFFERSPROC, DeleteRenderbuffers)          \
  X(PFNGLRENDERBUFFERSTORAGEMULTISAMPLEPROC, RenderbufferStorageMultisample) \
  /* textures (the CT slices drawn through ImGui's image API) */ \
  X(PFNGLGENTEXTURESPROC, GenTextures)                          \
  X(PFNGLBINDTEXTUREPROC, BindTexture)                          \
  X(PFNGLDELETETEXTURESPROC, DeleteTextures)                    \
  X(PFNGLTEXIMAGE2DPROC, TexImage2D)                            \
  X(PFNGLTEXPARAMETERIPROC, TexParameteri)                      \
  X(PFNGLPIXELSTOREIPROC, PixelStorei)

namespace acus::render::gl {

#define ACUS_GL_DECLARE(type, name) extern type name;
ACUS_GL_FUNCTIONS(ACUS_GL_DECLARE)
#undef ACUS_GL_DECLARE

}  // namespace acus::render::gl

namespace acus::render {

/// A context's function lookup (OSMesaGetProcAddress, glfwGetProcAddress) returning the
/// address of the named GL function, or nullptr when the context does not provide it.
using GetProcFn = void* (*)(const char* name);

/// Fills every pointer in acus::render::gl from `get_proc` for the current context; returns false
/// and lists the missing function names in `missing` (if given) when any is absent. Call it once
/// after a context is made current (pointers are process-wide, so all contexts must come from
/// the same GL implementation).
bool load_gl(GetProcFn get_proc, std::string* missing);

/// True once load_gl() has succeeded.
bool gl_loaded();

}  // namespace acus::render
